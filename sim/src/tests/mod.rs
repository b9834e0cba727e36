//! Scenario tests of the whole [`World`](crate::World), one concern per file.

mod contacts;
mod determinism;
mod lidar_world;
mod odometry;
mod reflex_robots;
mod reflex_wall;
mod respawn;
mod shuffle;
mod support;
