//! The one integration-test binary of the workspace: a module per topic.

mod framework;
mod fuzz;
mod opf;
mod pf;
mod vvc;
