//! Bodies of the arena and the ground-truth events of one step.

/// Something a lidar ray or a contact can touch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Body {
    /// The robot with this index.
    Robot(usize),
    /// Any of the four walls.
    Wall,
}

/// The firmware reflex of `robot` fired (counted at onset only: a transition out of `Drive`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReflexTrigger {
    /// Robot whose reflex fired.
    pub robot: usize,
    /// What the shortest frontal ray hit at that instant.
    pub cause: Body,
}

/// A physical contact began (onset of touching, checked every physics substep).
///
/// A robot–robot contact is reported once, with `robot` the smaller index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Contact {
    /// The robot in contact.
    pub robot: usize,
    /// What it touches.
    pub other: Body,
}

/// Ground truth recorded while simulating one period.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct StepEvents {
    /// The tick whose period was simulated: the commands of tick `n` were applied over
    /// `[n·T, (n+1)·T]` and the world is now at tick `n + 1`.
    pub tick: u64,
    /// Reflex onsets, in time order (robots in index order at the same instant).
    pub reflex_triggers: Vec<ReflexTrigger>,
    /// Contact onsets, in time order.
    pub contacts: Vec<Contact>,
    /// Smallest distance between two robot centres over the period's substeps
    /// (`f64::INFINITY` with a single robot).
    pub min_robot_distance_m: f64,
}
