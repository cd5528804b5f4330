//! Component tests: clipping, buffer contents, save/load, determinism.
