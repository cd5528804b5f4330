//! The IEEE 1547-2018 Volt-Var droop as a model-free base policy: each device sets its
//! reactive power from its own bus voltage, read from the observation.

use rdrl::{BaseDimError, BaseInput, BasePolicy};
use serde::{Deserialize, Serialize};

use crate::device::DeviceSet;

/// A piecewise-linear Volt-Var curve `Q(V) / S`: through the points `(v_k, q_k)`,
/// `k = 1..4`, flat outside `[v_1, v_4]`. `q > 0` injects reactive power (raises the
/// voltage); `S` is the device's rated apparent power.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoltVarCurve {
    /// Voltages `V1 < V2 ≤ V3 < V4`, p.u.
    pub v_pu: [f64; 4],
    /// Reactive power at each voltage, as a fraction of the rated apparent power `S`.
    pub q_per_s: [f64; 4],
}

impl Default for VoltVarCurve {
    fn default() -> Self {
        Self::ieee1547_category_b()
    }
}

impl VoltVarCurve {
    /// IEEE 1547-2018's default for Category B: `V = 0.92 / 0.98 / 1.02 / 1.08` p.u.,
    /// `Q = +44 % / 0 / 0 / −44 %` of `S`.
    pub fn ieee1547_category_b() -> Self {
        Self {
            v_pu: [0.92, 0.98, 1.02, 1.08],
            q_per_s: [0.44, 0.0, 0.0, -0.44],
        }
    }

    /// Checks finite points, `V1 < V2 ≤ V3 < V4` and `|q| ≤ 1`.
    pub fn validate(&self) -> Result<(), String> {
        let [v1, v2, v3, v4] = self.v_pu;
        let ordered = v1 < v2 && v2 <= v3 && v3 < v4;
        if !(ordered && self.v_pu.iter().all(|v| v.is_finite() && *v > 0.0)) {
            return Err(format!(
                "droop.v_pu = {:?}: need finite voltages V1 < V2 <= V3 < V4",
                self.v_pu
            ));
        }
        if !self.q_per_s.iter().all(|q| q.is_finite() && q.abs() <= 1.0) {
            return Err(format!(
                "droop.q_per_s = {:?}: each must be a finite fraction in [-1, 1] of the rating",
                self.q_per_s
            ));
        }
        Ok(())
    }

    /// `Q(V) / S`, linear between the points and flat outside them.
    pub fn q_per_s(&self, v_pu: f64) -> f64 {
        let (v, q) = (self.v_pu, self.q_per_s);
        if v_pu <= v[0] {
            return q[0];
        }
        for k in 0..3 {
            if v_pu <= v[k + 1] {
                let t = (v_pu - v[k]) / (v[k + 1] - v[k]);
                return q[k] + t * (q[k + 1] - q[k]);
            }
        }
        q[3]
    }
}

/// The droop base: device `k` at bus `i_k` sets `Q_k = clip(S_k · Q(V_{i_k}) / S, ±q_max,k)`
/// from the bus voltage in the observation `(P, Q, V, Q_G)` (the power flow at the
/// previous action, as a real inverter measures it), with `S_k = sqrt(q_max,k² + P̄_k²)`
/// (2.5 MVA for the paper's IB-ER, 2 MVA for its SVG). No network model is used.
#[derive(Debug, Clone)]
pub struct DroopBase {
    curve: VoltVarCurve,
    /// Index of each device's bus voltage in the observation.
    v_index: Vec<usize>,
    rating_mva: Vec<f64>,
    q_max_mvar: Vec<f64>,
}

impl DroopBase {
    /// The droop of every device of `devices` on a network of `n_bus` buses.
    pub fn new(curve: VoltVarCurve, n_bus: usize, devices: &DeviceSet) -> Result<Self, String> {
        curve.validate()?;
        Ok(Self {
            curve,
            v_index: devices
                .bus_indices()
                .iter()
                .map(|i| 2 * n_bus + i)
                .collect(),
            rating_mva: devices
                .devices()
                .iter()
                .map(|d| d.q_max_mvar.hypot(d.p_max_mw))
                .collect(),
            q_max_mvar: devices.devices().iter().map(|d| d.q_max_mvar).collect(),
        })
    }

    /// The curve.
    pub fn curve(&self) -> &VoltVarCurve {
        &self.curve
    }
}

impl BasePolicy for DroopBase {
    type Error = BaseDimError;

    fn action_dim(&self) -> usize {
        self.v_index.len()
    }

    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), BaseDimError> {
        let needed = self.v_index.iter().max().map_or(0, |i| i + 1);
        if out.len() != self.v_index.len() || input.obs.len() < needed {
            return Err(BaseDimError {
                expected: self.v_index.len(),
                got: out.len(),
            });
        }
        for (k, o) in out.iter_mut().enumerate() {
            let v = f64::from(input.obs[self.v_index[k]]);
            let q = self.rating_mva[k] * self.curve.q_per_s(v);
            *o = q.clamp(-self.q_max_mvar[k], self.q_max_mvar[k]) as f32;
        }
        Ok(())
    }
}
