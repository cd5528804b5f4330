//! The model-based base policies: MBO solves the OPF on the accurate network, AMBO on an
//! approximate one whose branch r and x are scaled; both apply their Q to the accurate
//! network, and the AC power flow there is the reported truth.

use serde::{Deserialize, Serialize};

use super::evaluate::{AcEvaluation, AcEvaluator};
use super::solver::Opf;
use super::{OpfConfig, OpfError, OpfSolution};
use crate::device::{DeviceSet, Scenario};
use crate::network::Network;

/// Which network model the OPF optimises on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PolicyModel {
    /// The accurate network: MBO, the ideal reference.
    Accurate,
    /// Branch r and x multiplied by `rx_scale`: AMBO, the paper's base policy.
    Approximate {
        /// Factor on every branch's r and x.
        rx_scale: f64,
    },
}

/// An action with its AC evaluation on the accurate network.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyOutcome {
    /// The OPF's answer (on its model network).
    pub solution: OpfSolution,
    /// The AC power flow of `solution.q_mvar` on the accurate network.
    pub ac: AcEvaluation,
}

/// An OPF on the model network plus an AC power flow on the accurate one.
pub struct ModelBasedPolicy {
    model: PolicyModel,
    opf: Opf,
    evaluator: AcEvaluator,
}

impl ModelBasedPolicy {
    /// A policy for the accurate network `net` with `devices`, optimising on `model`.
    pub fn new(
        net: &Network,
        devices: &DeviceSet,
        model: PolicyModel,
        config: &OpfConfig,
    ) -> Result<ModelBasedPolicy, OpfError> {
        config.validate()?;
        let opf = match model {
            PolicyModel::Accurate => Opf::new(net, devices, config)?,
            PolicyModel::Approximate { rx_scale } => {
                super::config::check_rx_scale(rx_scale).map_err(OpfError::Config)?;
                Opf::new(&net.with_scaled_impedance(rx_scale), devices, config)?
            }
        };
        Ok(ModelBasedPolicy {
            model,
            opf,
            evaluator: AcEvaluator::new(net, devices, config)?,
        })
    }

    /// MBO: the OPF on the accurate network.
    pub fn mbo(
        net: &Network,
        devices: &DeviceSet,
        config: &OpfConfig,
    ) -> Result<ModelBasedPolicy, OpfError> {
        ModelBasedPolicy::new(net, devices, PolicyModel::Accurate, config)
    }

    /// AMBO: the OPF on the network with r and x scaled by `config.rx_scale_for(net)`
    /// (1.5 for the 33- and 69-bus feeders, 1.3 for the 118-bus one by default).
    pub fn ambo(
        net: &Network,
        devices: &DeviceSet,
        config: &OpfConfig,
    ) -> Result<ModelBasedPolicy, OpfError> {
        let rx_scale = config.rx_scale_for(net)?;
        ModelBasedPolicy::new(net, devices, PolicyModel::Approximate { rx_scale }, config)
    }

    /// The model this policy optimises on.
    pub fn model(&self) -> PolicyModel {
        self.model
    }

    /// The action for a scenario (the OPF on the model network), without AC evaluation.
    pub fn act(&mut self, scenario: &Scenario) -> Result<OpfSolution, OpfError> {
        self.opf.solve(scenario)
    }

    /// The action and its AC evaluation on the accurate network.
    pub fn act_and_evaluate(&mut self, scenario: &Scenario) -> Result<PolicyOutcome, OpfError> {
        let solution = self.opf.solve(scenario)?;
        let ac = self.evaluator.evaluate(scenario, &solution.q_mvar)?;
        Ok(PolicyOutcome { solution, ac })
    }

    /// The OPF (on the model network).
    pub fn opf_mut(&mut self) -> &mut Opf {
        &mut self.opf
    }

    /// The AC evaluator on the accurate network.
    pub fn evaluator_mut(&mut self) -> &mut AcEvaluator {
        &mut self.evaluator
    }
}
