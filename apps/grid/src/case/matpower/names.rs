//! MATPOWER's column-name constants (`idx_bus`, `idx_brch`, `idx_gen`) and their values.

/// MATPOWER's `idx_bus` output names, in order (1-based column constants for the first 13).
pub(super) const IDX_BUS: [&str; 21] = [
    "PQ", "PV", "REF", "NONE", "BUS_I", "BUS_TYPE", "PD", "QD", "GS", "BS", "BUS_AREA", "VM", "VA",
    "BASE_KV", "ZONE", "VMAX", "VMIN", "LAM_P", "LAM_Q", "MU_VMAX", "MU_VMIN",
];
/// MATPOWER's `idx_brch` output names, in order.
pub(super) const IDX_BRCH: [&str; 21] = [
    "F_BUS",
    "T_BUS",
    "BR_R",
    "BR_X",
    "BR_B",
    "RATE_A",
    "RATE_B",
    "RATE_C",
    "TAP",
    "SHIFT",
    "BR_STATUS",
    "PF",
    "QF",
    "PT",
    "QT",
    "MU_SF",
    "MU_ST",
    "ANGMIN",
    "ANGMAX",
    "MU_ANGMIN",
    "MU_ANGMAX",
];

/// MATPOWER's `idx_gen` output names, in order.
pub(super) const IDX_GEN: [&str; 25] = [
    "GEN_BUS",
    "PG",
    "QG",
    "QMAX",
    "QMIN",
    "VG",
    "MBASE",
    "GEN_STATUS",
    "PMAX",
    "PMIN",
    "PC1",
    "PC2",
    "QC1MIN",
    "QC1MAX",
    "QC2MIN",
    "QC2MAX",
    "RAMP_AGC",
    "RAMP_10",
    "RAMP_30",
    "RAMP_Q",
    "APF",
    "MU_PMAX",
    "MU_PMIN",
    "MU_QMAX",
    "MU_QMIN",
];

/// The value MATPOWER's `idx_bus`/`idx_brch` gives the `col`-th output: bus types for the
/// first four outputs of `idx_bus` (PQ=1, PV=2, REF=3, NONE=4), 1-based column numbers
/// for the rest.
pub(super) fn idx_value(canon: &[&str], col: usize) -> f64 {
    if canon[0] == "PQ" {
        if col < 4 {
            (col + 1) as f64
        } else {
            (col - 3) as f64
        }
    } else {
        (col + 1) as f64
    }
}
