//! The two-table CSV network format of DESL-EPFL's benchmark grids and RL-ADN
//! (`Nodes_*.csv`, `Lines_*.csv`), read into a [`Case`].
//!
//! ```text
//! nodes:  NODES,Tb,PD,QD,Pct,Ict,Zct      node number, 1 = slack, load kW, kvar, ZIP shares
//! lines:  FROM,TO,R,X,B,STATUS,TAP        node numbers, series R and X in ohm, B, in service, ratio
//! ```
//!
//! The files carry no bases: the caller gives `S_base` (kVA) and the line-to-line
//! `V_base` (kV), and impedances become per unit on `Z_base = V_base² / S_base`
//! (kV² / MVA = Ω). Loads are constant power (`Pct` must be 1: the power flow has no ZIP
//! model); `B` is a total line-charging susceptance in p.u. The slack holds
//! `1.0∠0` unless [`NodeTableBases::slack_vm_pu`] says otherwise.

use super::{BranchRow, BusRow, BusType, Case};

/// The bases a node/line table pair is read on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeTableBases {
    /// System base, kVA.
    pub s_base_kva: f64,
    /// Line-to-line base voltage, kV.
    pub v_base_kv: f64,
    /// Slack voltage magnitude, p.u.
    pub slack_vm_pu: f64,
}

/// A table that is not a valid node or line table: file, line, field and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {what}")]
pub struct TableError {
    /// The file.
    pub file: String,
    /// 1-based line (the header is line 1; 0 = the file as a whole).
    pub line: usize,
    /// What is wrong, naming the field and value.
    pub what: String,
}

const NODE_COLUMNS: [&str; 7] = ["NODES", "Tb", "PD", "QD", "Pct", "Ict", "Zct"];
const LINE_COLUMNS: [&str; 7] = ["FROM", "TO", "R", "X", "B", "STATUS", "TAP"];

/// The data rows of `text` as `(line, fields)`, after checking the header is `columns`.
fn rows<'a>(
    text: &'a str,
    file: &str,
    columns: &[&str],
) -> Result<Vec<(usize, Vec<&'a str>)>, TableError> {
    let err = |line, what: String| TableError {
        file: file.to_string(),
        line,
        what,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    let header = lines
        .next()
        .map(|(_, h)| h.trim_start_matches('\u{feff}'))
        .unwrap_or("");
    let got: Vec<&str> = header.split(',').map(str::trim).collect();
    if got != columns {
        return Err(err(
            1,
            format!("header is `{header}`, expected `{}`", columns.join(",")),
        ));
    }
    let mut out = Vec::new();
    for (line, l) in lines.filter(|(_, l)| !l.is_empty()) {
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if fields.len() != columns.len() {
            return Err(err(
                line,
                format!("{} fields, expected {}", fields.len(), columns.len()),
            ));
        }
        out.push((line, fields));
    }
    if out.is_empty() {
        return Err(err(0, "no data rows".into()));
    }
    Ok(out)
}

/// Field `i` of a row as a finite number.
fn number(file: &str, line: usize, name: &str, text: &str) -> Result<f64, TableError> {
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| TableError {
            file: file.to_string(),
            line,
            what: format!("{name} = `{text}` is not a finite number"),
        })
}

/// Field `i` of a row as a positive integer (a node number).
fn node(file: &str, line: usize, name: &str, text: &str) -> Result<usize, TableError> {
    text.parse::<usize>()
        .ok()
        .filter(|&n| n > 0)
        .ok_or_else(|| TableError {
            file: file.to_string(),
            line,
            what: format!("{name} = `{text}` is not a positive node number"),
        })
}

/// Reads a node table and a line table into a [`Case`] named `name` (see the module
/// documentation for the format and units). Topology (one slack, radial, connected) is
/// checked by [`crate::network::Network::from_case`].
pub fn parse_node_tables(
    name: &str,
    nodes: (&str, &str),
    lines: (&str, &str),
    bases: NodeTableBases,
) -> Result<Case, TableError> {
    let (nodes_file, nodes_text) = nodes;
    let (lines_file, lines_text) = lines;
    let NodeTableBases {
        s_base_kva,
        v_base_kv,
        slack_vm_pu,
    } = bases;
    for (what, v) in [
        ("S_base", s_base_kva),
        ("V_base", v_base_kv),
        ("slack voltage", slack_vm_pu),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(TableError {
                file: nodes_file.to_string(),
                line: 0,
                what: format!("{what} = {v} must be a positive number"),
            });
        }
    }
    let base_mva = s_base_kva / 1000.0;
    let z_base = v_base_kv * v_base_kv / base_mva;
    let mut bus = Vec::new();
    for (line, f) in rows(nodes_text, nodes_file, &NODE_COLUMNS)? {
        let label = node(nodes_file, line, "NODES", f[0])?;
        let kind = match f[1] {
            "1" => BusType::Ref,
            "0" => BusType::Pq,
            other => {
                return Err(TableError {
                    file: nodes_file.to_string(),
                    line,
                    what: format!("Tb = `{other}` must be 1 (slack) or 0 (load node)"),
                })
            }
        };
        let pd_kw = number(nodes_file, line, "PD", f[2])?;
        let qd_kvar = number(nodes_file, line, "QD", f[3])?;
        let pct = number(nodes_file, line, "Pct", f[4])?;
        if pct != 1.0 {
            return Err(TableError {
                file: nodes_file.to_string(),
                line,
                what: format!(
                    "Pct = {pct}: only constant-power loads (Pct = 1, Ict = Zct = 0) are supported"
                ),
            });
        }
        if bus.iter().any(|b: &BusRow| b.number == label) {
            return Err(TableError {
                file: nodes_file.to_string(),
                line,
                what: format!("NODES = {label} appears twice"),
            });
        }
        bus.push(BusRow {
            number: label,
            kind,
            pd_mw: pd_kw / 1000.0,
            qd_mvar: qd_kvar / 1000.0,
            gs_mw: 0.0,
            bs_mvar: 0.0,
            vm_pu: if kind == BusType::Ref {
                slack_vm_pu
            } else {
                1.0
            },
            va_deg: 0.0,
            base_kv: v_base_kv,
            vmax_pu: 1.05,
            vmin_pu: 0.95,
            line,
        });
    }
    let mut branch = Vec::new();
    for (line, f) in rows(lines_text, lines_file, &LINE_COLUMNS)? {
        let from = node(lines_file, line, "FROM", f[0])?;
        let to = node(lines_file, line, "TO", f[1])?;
        for (field, n) in [("FROM", from), ("TO", to)] {
            if !bus.iter().any(|b| b.number == n) {
                return Err(TableError {
                    file: lines_file.to_string(),
                    line,
                    what: format!("{field} = {n} is not a node of `{nodes_file}`"),
                });
            }
        }
        let r = number(lines_file, line, "R", f[2])?;
        let x = number(lines_file, line, "X", f[3])?;
        if r < 0.0 || x < 0.0 || r + x == 0.0 {
            return Err(TableError {
                file: lines_file.to_string(),
                line,
                what: format!("R = {r}, X = {x} ohm: both must be non-negative and not both zero"),
            });
        }
        let b = number(lines_file, line, "B", f[4])?;
        let in_service = match f[5] {
            "1" => true,
            "0" => false,
            other => {
                return Err(TableError {
                    file: lines_file.to_string(),
                    line,
                    what: format!("STATUS = `{other}` must be 1 or 0"),
                })
            }
        };
        let tap = number(lines_file, line, "TAP", f[6])?;
        if tap <= 0.0 {
            return Err(TableError {
                file: lines_file.to_string(),
                line,
                what: format!("TAP = {tap} must be positive"),
            });
        }
        branch.push(BranchRow {
            from,
            to,
            r_pu: r / z_base,
            x_pu: x / z_base,
            b_pu: b,
            rate_a_mva: 0.0,
            ratio: tap,
            shift_deg: 0.0,
            in_service,
            line,
        });
    }
    Ok(Case {
        name: name.to_string(),
        source: format!("{nodes_file} + {lines_file}"),
        base_mva,
        bus,
        gen: Vec::new(),
        branch,
        gencost: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const NODES: &str = "NODES,Tb,PD,QD,Pct,Ict,Zct\n1,1,0,0,1,0,0\n2,0,100,50,1,0,0\n";
    const LINES: &str = "FROM,TO,R,X,B,STATUS,TAP\n1,2,1.21,2.42,0,1,1\n";
    const BASES: NodeTableBases = NodeTableBases {
        s_base_kva: 1000.0,
        v_base_kv: 11.0,
        slack_vm_pu: 1.0,
    };

    #[test]
    fn impedances_and_loads_come_out_per_unit() {
        let case = parse_node_tables("two", ("n.csv", NODES), ("l.csv", LINES), BASES).unwrap();
        // Z_base = 11² / 1 = 121 Ω.
        assert!((case.branch[0].r_pu - 0.01).abs() < 1e-15);
        assert!((case.branch[0].x_pu - 0.02).abs() < 1e-15);
        assert_eq!((case.base_mva, case.bus[1].pd_mw), (1.0, 0.1));
        assert_eq!(case.bus[0].kind, BusType::Ref);
    }

    #[test]
    fn bad_fields_are_named_with_file_and_line() {
        let bad = NODES.replace("2,0,100", "2,0,abc");
        let e = parse_node_tables("x", ("n.csv", &bad), ("l.csv", LINES), BASES).unwrap_err();
        assert_eq!((e.file.as_str(), e.line), ("n.csv", 3));
        assert!(e.what.contains("PD = `abc`"), "{e}");
        let bad = LINES.replace("1,2,", "1,7,");
        let e = parse_node_tables("x", ("n.csv", NODES), ("l.csv", &bad), BASES).unwrap_err();
        assert!(e.to_string().starts_with("l.csv:2: TO = 7"), "{e}");
        let e =
            parse_node_tables("x", ("n.csv", "A,B\n1,2\n"), ("l.csv", LINES), BASES).unwrap_err();
        assert_eq!(e.line, 1);
        let bad = NODES.replace("2,0,100,50,1", "2,0,100,50,0.5");
        assert!(parse_node_tables("x", ("n.csv", &bad), ("l.csv", LINES), BASES).is_err());
    }
}
