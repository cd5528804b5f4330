//! The batteries: where they are, their limits, and the power that keeps each state of
//! charge inside its limits over one step.
//!
//! Energy is integrated over the real step: `e' = e + p Δt` (kWh, `p` in kW, positive =
//! charging, efficiency 1). RL-ADN 0.1.3 integrates over 5 minutes while its data step is
//! 15 (`apps/ess/data/TASK.md` §3), so its batteries move three times the energy they
//! book; here they do not.

use grid::dispatch::StorageSite;
use grid::network::Network;
use rdrl::BoxSpace;
use serde::{Deserialize, Serialize};

use crate::data::DT_H;

/// One battery.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Battery {
    /// Node label in the network files (1-based).
    pub node: usize,
    /// Capacity, kWh.
    pub capacity_kwh: f64,
    /// Charge and discharge limit, kW.
    pub power_max_kw: f64,
    /// Lowest state of charge (share of capacity).
    pub soc_min: f64,
    /// Highest state of charge.
    pub soc_max: f64,
    /// State of charge at the start of each day.
    pub soc_start: f64,
}

/// The batteries of a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<Battery>", into = "Vec<Battery>")]
pub struct Fleet {
    batteries: Vec<Battery>,
}

impl TryFrom<Vec<Battery>> for Fleet {
    type Error = String;
    fn try_from(batteries: Vec<Battery>) -> Result<Self, String> {
        Fleet::new(batteries)
    }
}

impl From<Fleet> for Vec<Battery> {
    fn from(f: Fleet) -> Self {
        f.batteries
    }
}

impl Fleet {
    /// Checks each battery: `0 ≤ soc_min ≤ soc_start ≤ soc_max ≤ 1`, positive capacity
    /// and power.
    pub fn new(batteries: Vec<Battery>) -> Result<Fleet, String> {
        if batteries.is_empty() {
            return Err("a fleet needs at least one battery".into());
        }
        for (i, b) in batteries.iter().enumerate() {
            let pos = |v: f64| v.is_finite() && v > 0.0;
            if !(pos(b.capacity_kwh) && pos(b.power_max_kw)) {
                return Err(format!(
                    "battery {i} (node {}): capacity_kwh = {} and power_max_kw = {} must be positive",
                    b.node, b.capacity_kwh, b.power_max_kw
                ));
            }
            if !(0.0 <= b.soc_min
                && b.soc_min <= b.soc_start
                && b.soc_start <= b.soc_max
                && b.soc_min < b.soc_max
                && b.soc_max <= 1.0)
            {
                return Err(format!(
                    "battery {i} (node {}): needs 0 ≤ soc_min ≤ soc_start ≤ soc_max ≤ 1 and soc_min < soc_max, got {} ≤ {} ≤ {}",
                    b.node, b.soc_min, b.soc_start, b.soc_max
                ));
            }
        }
        Ok(Fleet { batteries })
    }

    /// RL-ADN 0.1.3's fleet: 1 MWh, ±300 kW, SoC in [0.2, 0.8] from 0.4, at the five
    /// feeder ends, nodes 12, 16, 27, 30, 34 of the files (its code's 0-based bus
    /// indices 11, 15, 26, 29, 33).
    pub fn rl_adn() -> Fleet {
        let b = |node| Battery {
            node,
            capacity_kwh: 1000.0,
            power_max_kw: 300.0,
            soc_min: 0.2,
            soc_max: 0.8,
            soc_start: 0.4,
        };
        Fleet {
            batteries: vec![b(12), b(16), b(27), b(30), b(34)],
        }
    }

    /// The batteries.
    pub fn batteries(&self) -> &[Battery] {
        &self.batteries
    }

    /// Number of batteries.
    pub fn len(&self) -> usize {
        self.batteries.len()
    }

    /// Never true (a fleet has a battery).
    pub fn is_empty(&self) -> bool {
        self.batteries.is_empty()
    }

    /// Dense bus index of each battery on `net`.
    pub fn buses(&self, net: &Network) -> Result<Vec<usize>, String> {
        self.batteries
            .iter()
            .map(|b| {
                net.bus_index(b.node)
                    .filter(|&i| i != net.slack)
                    .ok_or_else(|| {
                        format!("battery node {} is not a load node of {}", b.node, net.name)
                    })
            })
            .collect()
    }

    /// The action box `[−p̄, p̄]` (kW).
    pub fn action_space(&self) -> BoxSpace {
        let hi: Vec<f32> = self
            .batteries
            .iter()
            .map(|b| b.power_max_kw as f32)
            .collect();
        let lo = hi.iter().map(|h| -h).collect();
        BoxSpace::new(lo, hi).expect("a fleet's limits are positive and finite")
    }

    /// Energy at the start of a day, kWh.
    pub fn start_energy_kwh(&self) -> Vec<f64> {
        self.batteries
            .iter()
            .map(|b| b.soc_start * b.capacity_kwh)
            .collect()
    }

    /// The powers (kW) that keep every battery within its limits after one step from
    /// energies `e` (kWh): `[max(−p̄, (e_min − e)/Δt), min(p̄, (e_max − e)/Δt)]`, rounded
    /// inward to `f32` so that any `f32` action inside is safe.
    pub fn bounds(&self, energy_kwh: &[f64]) -> BoxSpace {
        self.bounds_returning(energy_kwh, None)
    }

    /// [`Self::bounds`], and with `back = Some((e_s, k))` also the powers after which
    /// each battery can still return to its energy `e_s` in the `k` steps left:
    /// `|e + p Δt − e_s| ≤ p̄ Δt k`. Where that leaves (almost) a single power, the box is
    /// [`RETURN_SLACK_KW`](crate::task::RETURN_SLACK_KW) wide around it, inside the limits.
    pub fn bounds_returning(&self, energy_kwh: &[f64], back: Option<(&[f64], usize)>) -> BoxSpace {
        let (mut lo, mut hi) = (Vec::new(), Vec::new());
        for (i, (b, &e)) in self.batteries.iter().zip(energy_kwh).enumerate() {
            let mut l = (-b.power_max_kw).max((b.soc_min * b.capacity_kwh - e) / DT_H);
            let mut h = b.power_max_kw.min((b.soc_max * b.capacity_kwh - e) / DT_H);
            match back {
                None => {
                    l = l.min(0.0);
                    h = h.max(0.0);
                }
                Some((start, k)) => {
                    let to_start = (start[i] - e) / DT_H;
                    let reach = b.power_max_kw * k as f64;
                    l = l.max(to_start - reach);
                    h = h.min(to_start + reach);
                    let slack = crate::task::RETURN_SLACK_KW;
                    if h - l < slack {
                        let p = b.power_max_kw;
                        l = (0.5 * (l + h) - slack / 2.0).clamp(-p, p - slack);
                        h = l + slack;
                    }
                }
            }
            lo.push(inward(l, true));
            hi.push(inward(h, false));
        }
        BoxSpace::new(lo, hi).expect("lo < hi: the bounds are at least a slack wide")
    }

    /// The energies after applying `p_kw` for one step, kept inside the limits (a
    /// rounding guard: an action inside [`Self::bounds`] never needs it).
    pub fn step_energy(&self, energy_kwh: &mut [f64], p_kw: &[f64]) {
        for ((b, e), p) in self.batteries.iter().zip(energy_kwh).zip(p_kw) {
            *e = (*e + p * DT_H).clamp(b.soc_min * b.capacity_kwh, b.soc_max * b.capacity_kwh);
        }
    }

    /// The fleet as dispatch sites on `net` (MW, MWh).
    pub fn sites(&self, net: &Network) -> Result<Vec<StorageSite>, String> {
        Ok(self
            .buses(net)?
            .into_iter()
            .zip(&self.batteries)
            .map(|(bus, b)| StorageSite {
                bus,
                energy_min_mwh: b.soc_min * b.capacity_kwh / 1000.0,
                energy_max_mwh: b.soc_max * b.capacity_kwh / 1000.0,
                power_max_mw: b.power_max_kw / 1000.0,
            })
            .collect())
    }
}

/// `x` as an `f32` inside the bound it is: not below `x` for a lower bound, not above
/// it for an upper one.
fn inward(x: f64, lower: bool) -> f32 {
    let f = x as f32;
    match (lower, (f as f64) < x, (f as f64) > x) {
        (true, true, _) => f.next_up(),
        (false, _, true) => f.next_down(),
        _ => f,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_keep_the_state_of_charge_inside_whatever_the_start() {
        let fleet = Fleet::rl_adn();
        // 1000 kWh, SoC 0.79: at most 40 kW of charging in 15 minutes; discharge at 300.
        let b = fleet.bounds(&[790.0; 5]);
        assert!(
            (b.hi()[0] - 40.0).abs() < 1e-4 && b.lo()[0] == -300.0,
            "{b:?}"
        );
        let b = fleet.bounds(&[200.0; 5]);
        assert_eq!((b.lo()[0], b.hi()[0]), (0.0, 300.0));
        for k in 0..=600 {
            let e0 = 200.0 + k as f64;
            let b = fleet.bounds(&[e0; 5]);
            for p in [b.lo()[0], b.hi()[0]] {
                let mut e = [e0; 5];
                let raw = e0 + p as f64 * DT_H;
                fleet.step_energy(&mut e, &[p as f64; 5]);
                assert!((200.0..=800.0).contains(&raw), "{e0} {p} → {raw}");
                assert_eq!(e[0], raw);
            }
        }
        assert!(Fleet::new(vec![]).is_err());
        // Returning to the start: from any reachable energy, every action inside the
        // bounds keeps the start within reach, and the last step leaves one power (to the
        // slack) that lands on it, inside [−p̄, p̄] even at full power.
        let start = [400.0; 5];
        for k in 0..=96usize {
            let reach = 300.0 * DT_H * (k + 1) as f64;
            for e0 in [200.0, 250.5, 400.0, 475.0, 800.0] {
                if (e0 - 400.0f64).abs() > reach + 1e-9 {
                    continue;
                }
                let b = fleet.bounds_returning(&[e0; 5], Some((&start, k)));
                assert!(b.lo()[0] >= -300.0 && b.hi()[0] <= 300.0, "{k} {e0} {b:?}");
                for p in [b.lo()[0], b.hi()[0]] {
                    let e1 = e0 + p as f64 * DT_H;
                    let left = 300.0 * DT_H * k as f64;
                    let slack = crate::task::RETURN_SLACK_KW * DT_H;
                    assert!((e1 - 400.0).abs() <= left + slack, "{k} {e0} {p} → {e1}");
                    assert!((200.0 - 1e-9..=800.0 + 1e-9).contains(&e1), "{e1}");
                }
            }
        }
        let mut bad = Fleet::rl_adn().batteries().to_vec();
        bad[0].soc_start = 0.9;
        assert!(Fleet::new(bad).unwrap_err().contains("soc_start"));
    }
}
