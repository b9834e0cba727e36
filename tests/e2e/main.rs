//! End-to-end tests: real `arena` and `arena-agent` processes talking over real Zenoh sessions
//! on loopback. Every wait is bounded; every process is killed by PID if a test fails.

mod batch;
mod distributed;
mod episodes;
mod faults;
mod foxglove;
mod learning;
mod lockstep;
mod outage;
mod paper;
mod records;
mod relay;
mod ros2;
mod scale;
mod secure;
mod slurm;
mod study;
mod support;
mod tls;
mod topology;
mod view;
