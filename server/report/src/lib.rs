//! The paper report (in progress).
