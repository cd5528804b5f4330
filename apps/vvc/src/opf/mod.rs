//! The model-based OPF base policy (DistFlow SOCP solved by clarabel).
