//! Controllable devices (IB-ERs and SVGs): placement and reactive-power bounds.
