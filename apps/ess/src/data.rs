//! The RL-ADN 34-node feeder and its 169 days of 15-minute load, PV and price, embedded
//! (`apps/ess/data/`, MIT licence, Hou et al. 2024; the data sheet there says where each
//! column comes from and its units).
//!
//! A [`Series`] holds, per day and slot, the net load (load − PV, MW) of every bus of the
//! network (0 at the substation: its load column is dropped, as RL-ADN drops it) and the
//! price (€/MWh). Reactive load is 0 everywhere, as in RL-ADN.

use std::collections::BTreeMap;

use grid::case::{parse_node_tables, NodeTableBases};
use grid::network::Network;

/// Slots per day (15 minutes each).
pub const SLOTS: usize = 96;
/// Slot length, hours.
pub const DT_H: f64 = 0.25;

const NODES: (&str, &str) = (
    "apps/ess/data/network/nodes_34.csv",
    include_str!("../data/network/nodes_34.csv"),
);
const LINES: (&str, &str) = (
    "apps/ess/data/network/lines_34.csv",
    include_str!("../data/network/lines_34.csv"),
);
const SERIES: (&str, &str) = (
    "apps/ess/data/time_series_34.csv",
    include_str!("../data/time_series_34.csv"),
);
const PV_COLUMNS: (&str, &str) = (
    "apps/ess/data/pv_columns_34.csv",
    include_str!("../data/pv_columns_34.csv"),
);

/// RL-ADN's bases: 1000 kVA, 11 kV, slack at 1.0 p.u.
pub const BASES: NodeTableBases = NodeTableBases {
    s_base_kva: 1000.0,
    v_base_kv: 11.0,
    slack_vm_pu: 1.0,
};

/// Bad data: the file, line and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DataError {
    /// A network table.
    #[error(transparent)]
    Table(#[from] grid::case::TableError),
    /// The network.
    #[error(transparent)]
    Network(#[from] grid::network::NetworkError),
    /// The time series.
    #[error("{file}:{line}: {what}")]
    Series {
        /// File.
        file: String,
        /// 1-based line (0: the file as a whole).
        line: usize,
        /// What is wrong.
        what: String,
    },
}

/// The embedded 34-node feeder.
pub fn feeder() -> Result<Network, DataError> {
    let case = parse_node_tables("rladn34", NODES, LINES, BASES)?;
    Ok(Network::from_case(&case)?)
}

/// One day: its date, net load per slot and bus (MW) and price per slot (€/MWh).
#[derive(Debug, Clone, PartialEq)]
pub struct Day {
    /// `YYYY-MM-DD` (UTC).
    pub date: String,
    /// Net load (load − PV) per slot and dense bus index, MW.
    pub net_load_mw: Vec<Vec<f64>>,
    /// Price per slot, €/MWh.
    pub price: Vec<f64>,
}

/// The whole series, and the train/test split of RL-ADN's data manager.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Every day, in date order.
    pub days: Vec<Day>,
    /// Indices into `days` of the training days (the first `⌊0.75 n⌋` of each month).
    pub train: Vec<usize>,
    /// The rest: the test days.
    pub test: Vec<usize>,
    /// Fields that were empty and were filled by linear interpolation: `(line, column)`.
    pub filled: Vec<(usize, String)>,
}

impl Series {
    /// The embedded series on `net` (whose bus numbers must be the file's node labels).
    pub fn embedded(net: &Network) -> Result<Series, DataError> {
        Series::parse(net, SERIES, PV_COLUMNS)
    }

    /// Reads a series in the layout of `time_series_34.csv` and `pv_columns_34.csv` (each
    /// `(file name, text)`).
    pub fn parse(
        net: &Network,
        series: (&str, &str),
        pv_columns: (&str, &str),
    ) -> Result<Series, DataError> {
        let (file, text) = series;
        let err = |line: usize, what: String| DataError::Series {
            file: file.to_string(),
            line,
            what,
        };
        let pv_of = pv_map(net, pv_columns)?;
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
        let header: Vec<&str> = lines
            .next()
            .map(|(_, h)| h.split(',').collect())
            .unwrap_or_default();
        let col = |name: &str| {
            header
                .iter()
                .position(|h| *h == name)
                .ok_or_else(|| err(1, format!("no column `{name}`")))
        };
        let load_cols: Vec<Option<usize>> = net
            .bus_numbers
            .iter()
            .enumerate()
            .map(|(i, n)| {
                if i == net.slack {
                    Ok(None)
                } else {
                    col(&format!("active_power_node_{n}")).map(Some)
                }
            })
            .collect::<Result<_, _>>()?;
        let pv_cols: Vec<Option<usize>> = pv_of
            .iter()
            .map(|c| c.as_deref().map(col).transpose())
            .collect::<Result<_, _>>()?;
        let price_col = col("price")?;
        if header.first() != Some(&"date_time") {
            return Err(err(1, "the first column must be `date_time`".into()));
        }
        // Rows as numbers, empty fields as NaN (filled below).
        let mut stamps = Vec::new();
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for (line, l) in lines.filter(|(_, l)| !l.trim().is_empty()) {
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != header.len() {
                return Err(err(
                    line,
                    format!("{} fields, the header has {}", f.len(), header.len()),
                ));
            }
            let mut row = Vec::with_capacity(f.len());
            for (k, v) in f.iter().enumerate().skip(1) {
                let x = if v.is_empty() {
                    f64::NAN
                } else {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| {
                            err(
                                line,
                                format!("{} = `{v}` is not a finite number", header[k]),
                            )
                        })?
                };
                row.push(x);
            }
            stamps.push((line, f[0].to_string()));
            rows.push(row);
        }
        // Empty fields: linear interpolation between the neighbouring rows.
        let mut filled = Vec::new();
        for r in 0..rows.len() {
            for k in 0..rows[r].len() {
                if rows[r][k].is_nan() {
                    let (line, _) = stamps[r];
                    let (Some(prev), Some(next)) = (
                        r.checked_sub(1).map(|p| rows[p][k]),
                        rows.get(r + 1).map(|n| n[k]),
                    ) else {
                        return Err(err(
                            line,
                            format!("{} is empty in the first or last row", header[k + 1]),
                        ));
                    };
                    if prev.is_nan() || next.is_nan() {
                        return Err(err(
                            line,
                            format!("{} is empty in two rows in a row", header[k + 1]),
                        ));
                    }
                    rows[r][k] = 0.5 * (prev + next);
                    filled.push((line, header[k + 1].to_string()));
                }
            }
        }
        // Group by date; each day needs its 96 slots in order.
        let mut by_date: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for (r, (line, stamp)) in stamps.iter().enumerate() {
            let (date, slot) = parse_stamp(stamp).ok_or_else(|| {
                err(*line, format!("date_time = `{stamp}` is not `YYYY-MM-DD HH:MM:SS+00:00` on a 15-minute step"))
            })?;
            let day = by_date.entry(date).or_default();
            if slot != day.len() {
                return Err(err(
                    *line,
                    format!(
                        "date_time = `{stamp}` is slot {slot}, expected slot {} of its day",
                        day.len()
                    ),
                ));
            }
            day.push(r);
        }
        let n = net.n_bus();
        let mut days = Vec::with_capacity(by_date.len());
        for (date, idx) in by_date {
            if idx.len() != SLOTS {
                let (line, _) = stamps[idx[0]];
                return Err(err(
                    line,
                    format!("{date} has {} rows, a day needs {SLOTS}", idx.len()),
                ));
            }
            let mut net_load_mw = Vec::with_capacity(SLOTS);
            let mut price = Vec::with_capacity(SLOTS);
            for &r in &idx {
                let v = |c: usize| rows[r][c - 1];
                let mut loads = vec![0.0; n];
                for i in 0..n {
                    if let Some(c) = load_cols[i] {
                        let pv = pv_cols[i].map(v).unwrap_or(0.0);
                        loads[i] = (v(c) - pv) / 1000.0;
                    }
                }
                net_load_mw.push(loads);
                price.push(v(price_col));
            }
            days.push(Day {
                date,
                net_load_mw,
                price,
            });
        }
        let (train, test) = split_by_month(&days);
        if train.is_empty() || test.is_empty() {
            return Err(err(
                0,
                format!(
                    "{} whole days give {} training and {} test days: each month's first 75 % of days train (and make the MPC's forecast), the rest test; give at least two days of one month",
                    days.len(),
                    train.len(),
                    test.len()
                ),
            ));
        }
        Ok(Series {
            days,
            train,
            test,
            filled,
        })
    }

    /// The operator's forecast for a day it does not know: each slot's mean over the
    /// training days (net load per bus, MW, and price, €/MWh).
    pub fn training_mean(&self) -> Day {
        let n_bus = self.days[0].net_load_mw[0].len();
        let k = self.train.len().max(1) as f64;
        let mut mean = Day {
            date: "training-mean".into(),
            net_load_mw: vec![vec![0.0; n_bus]; SLOTS],
            price: vec![0.0; SLOTS],
        };
        for &d in &self.train {
            let day = &self.days[d];
            for t in 0..SLOTS {
                for i in 0..n_bus {
                    mean.net_load_mw[t][i] += day.net_load_mw[t][i] / k;
                }
                mean.price[t] += day.price[t] / k;
            }
        }
        mean
    }
}

/// `(date, slot)` of `YYYY-MM-DD HH:MM:SS+00:00`; the seconds are ignored (one row of the
/// file is stamped a second late), the minutes must be a multiple of 15.
fn parse_stamp(stamp: &str) -> Option<(String, usize)> {
    let (date, time) = stamp.split_once(' ')?;
    let time = time.strip_suffix("+00:00")?;
    let mut parts = time.split(':').map(|p| p.parse::<usize>().ok());
    let (h, m, s) = (parts.next()??, parts.next()??, parts.next()??);
    let ok_date = date.len() == 10 && date.as_bytes()[4] == b'-' && date.as_bytes()[7] == b'-';
    (ok_date && h < 24 && m % 15 == 0 && s < 60).then(|| (date.to_string(), h * 4 + m / 15))
}

/// Node → PV column name (`None`: no PV), from `pv_columns_34.csv`.
fn pv_map(net: &Network, pv_columns: (&str, &str)) -> Result<Vec<Option<String>>, DataError> {
    let (file, text) = pv_columns;
    let mut out = vec![None; net.n_bus()];
    for (i, l) in text.lines().enumerate().skip(1) {
        let err = |what: String| DataError::Series {
            file: file.to_string(),
            line: i + 1,
            what,
        };
        let (node, column) = l
            .split_once(',')
            .ok_or_else(|| err(format!("`{l}` is not `node,pv_column`")))?;
        let bus = node
            .parse::<usize>()
            .ok()
            .and_then(|n| net.bus_index(n))
            .ok_or_else(|| err(format!("node = `{node}` is not a node of the network")))?;
        if !column.is_empty() {
            out[bus] = Some(column.to_string());
        }
    }
    Ok(out)
}

/// RL-ADN's split: for each calendar month, the first `⌊0.75 n⌋` of its `n` days train.
fn split_by_month(days: &[Day]) -> (Vec<usize>, Vec<usize>) {
    let mut months: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, d) in days.iter().enumerate() {
        months.entry(&d.date[..7]).or_default().push(i);
    }
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for idx in months.values() {
        let k = (0.75 * idx.len() as f64).floor() as usize;
        train.extend_from_slice(&idx[..k]);
        test.extend_from_slice(&idx[k..]);
    }
    (train, test)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_series_has_rl_adns_days_and_split() {
        let net = feeder().unwrap();
        assert_eq!(net.n_bus(), 34);
        let s = Series::embedded(&net).unwrap();
        assert_eq!((s.days.len(), s.train.len(), s.test.len()), (169, 124, 45));
        assert_eq!(s.days[0].date, "2020-07-17");
        // The malformed row of 2020-08-25 20:30:01: 34 PV fields (6 kept columns) and the
        // price were empty and are interpolated (PV 0 at night, price 39.9).
        assert_eq!(s.filled.len(), 7, "{:?}", s.filled);
        let d = s.days.iter().position(|d| d.date == "2020-08-25").unwrap();
        assert!((s.days[d].price[82] - 39.9).abs() < 1e-12);
        assert!(s.test.contains(&d));
        // Net load at the slack is 0 (its column is dropped).
        assert!(s
            .days
            .iter()
            .all(|d| d.net_load_mw.iter().all(|r| r[0] == 0.0)));
    }

    #[test]
    fn a_bad_row_is_named_by_file_line_and_field() {
        let net = feeder().unwrap();
        let text = SERIES.1;
        let second_line_end = text.match_indices('\n').nth(1).unwrap().0;
        let (head, tail) = text.split_at(second_line_end);
        let broken = head.replacen(",97.44119,", ",abc,", 1) + tail;
        let e = Series::parse(&net, ("ts.csv", &broken), PV_COLUMNS).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("ts.csv:2: active_power_node_1 = `abc`"),
            "{e}"
        );
        let shifted = text.replacen("2020-07-17 00:15:00", "2020-07-17 00:20:00", 1);
        let e = Series::parse(&net, ("ts.csv", &shifted), PV_COLUMNS).unwrap_err();
        assert!(e.to_string().contains("ts.csv:3: date_time"), "{e}");
    }

    /// Found by the fuzzer: a header-only series panicked in `training_mean`; a series of
    /// one day gave an empty training set, so the MPC would have forecast zeros.
    #[test]
    fn a_series_without_training_or_test_days_is_refused() {
        let net = feeder().unwrap();
        let header = SERIES.1.lines().next().unwrap();
        let one_day: String = SERIES
            .1
            .lines()
            .take(1 + SLOTS)
            .map(|l| format!("{l}\n"))
            .collect();
        for (text, days) in [(format!("{header}\n"), 0), (one_day, 1)] {
            let e = Series::parse(&net, ("ts.csv", &text), PV_COLUMNS).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with(&format!("ts.csv:0: {days} whole days give 0 training")),
                "{e}"
            );
        }
    }
}
