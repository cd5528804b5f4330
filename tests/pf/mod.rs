//! Parser, network and power-flow tests.

mod invariants;
mod network;
mod parser;
mod reference;
