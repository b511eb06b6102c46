//! The black-box suite of `tests/api.rs`, test for test, against two API
//! nodes (`raceline serve --workers 0`) and two `raceline worker` processes
//! on a private PostgreSQL behind a round-robin proxy, so that
//! `cargo test --profile tests` checks the cluster as it checks one process on
//! SQLite. The suite picks the cluster because this binary's name starts
//! with `api_cluster` (see `Server::shared`).

#[path = "api.rs"]
mod suite;
