//! The devices of one network, validated against it, with their dense bus indices.

use super::*;

/// The devices of one network, validated against it, with their dense bus indices.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviceSet {
    pub(super) devices: Vec<Device>,
    pub(super) bus_index: Vec<usize>,
    pub(super) ib_er_of: Vec<Option<usize>>,
    pub(super) n_ib_er: usize,
}

impl DeviceSet {
    /// Validates `devices` against `net`: at least one device, every bus in the network
    /// and of PQ kind, bounds finite and non-negative. Several devices may share a bus.
    pub fn for_network(net: &Network, devices: &[Device]) -> Result<DeviceSet, DeviceError> {
        if devices.is_empty() {
            return Err(DeviceError::NoDevices);
        }
        let mut bus_index = Vec::with_capacity(devices.len());
        let mut ib_er_of = Vec::with_capacity(devices.len());
        let mut n_ib_er = 0;
        for (k, d) in devices.iter().enumerate() {
            d.check(k)?;
            let i = net
                .bus_index(d.bus_number)
                .ok_or_else(|| DeviceError::UnknownBus {
                    device: k,
                    kind: d.kind,
                    bus_number: d.bus_number,
                    network: net.name.clone(),
                })?;
            if net.kinds[i] != BusKind::Pq {
                return Err(DeviceError::NotPqBus {
                    device: k,
                    bus_number: d.bus_number,
                    kind: net.kinds[i],
                });
            }
            bus_index.push(i);
            if d.kind == DeviceKind::IbEr {
                ib_er_of.push(Some(n_ib_er));
                n_ib_er += 1;
            } else {
                ib_er_of.push(None);
            }
        }
        Ok(DeviceSet {
            devices: devices.to_vec(),
            bus_index,
            ib_er_of,
            n_ib_er,
        })
    }

    /// The paper's devices for a network that is one of the embedded feeders
    /// ([`Network::embedded_match`], by content, not by name), validated; `None` for any
    /// other network.
    pub fn paper_default(net: &Network) -> Option<Result<DeviceSet, DeviceError>> {
        net.embedded_match()
            .and_then(paper_default_devices)
            .map(|d| DeviceSet::for_network(net, &d))
    }

    /// The devices in order.
    pub fn devices(&self) -> &[Device] {
        &self.devices
    }

    /// Number of devices (the action dimension).
    pub fn len(&self) -> usize {
        self.devices.len()
    }

    /// Always false: a set has at least one device.
    pub fn is_empty(&self) -> bool {
        self.devices.is_empty()
    }

    /// Number of IB-ERs (the length of `Scenario::der_p_mw`).
    pub fn n_ib_er(&self) -> usize {
        self.n_ib_er
    }

    /// Dense bus index of each device.
    pub fn bus_indices(&self) -> &[usize] {
        &self.bus_index
    }

    /// MATPOWER bus number of each device.
    pub fn bus_numbers(&self) -> Vec<usize> {
        self.devices.iter().map(|d| d.bus_number).collect()
    }

    /// For each device, its position among the IB-ERs (`None` for an SVG).
    pub fn ib_er_positions(&self) -> &[Option<usize>] {
        &self.ib_er_of
    }

    /// Reactive-power bounds `(q_min, q_max)` of each device, MVAr.
    pub fn q_bounds_mvar(&self) -> Vec<(f64, f64)> {
        self.devices
            .iter()
            .map(|d| (-d.q_max_mvar, d.q_max_mvar))
            .collect()
    }

    /// Checks a device reactive-power vector: one finite value per device (bounds are not
    /// checked, the power flow accepts any Q).
    pub fn check_q(&self, q_mvar: &[f64]) -> Result<(), DeviceError> {
        if q_mvar.len() != self.len() {
            return Err(DeviceError::BadQ(format!(
                "{} values given, {} devices",
                q_mvar.len(),
                self.len()
            )));
        }
        if let Some(k) = q_mvar.iter().position(|q| !q.is_finite()) {
            return Err(DeviceError::BadQ(format!(
                "device {k} has non-finite Q {}",
                q_mvar[k]
            )));
        }
        Ok(())
    }
}
