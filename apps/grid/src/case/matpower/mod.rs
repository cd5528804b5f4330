//! A strict reader for MATPOWER case files (format version 2).
//!
//! It accepts the `mpc.baseMVA`, `mpc.bus`, `mpc.gen`, `mpc.branch` and `mpc.gencost`
//! blocks in any order (rows separated by newlines or `;`, numbers by tabs, spaces or
//! commas, `%` comments, `...` continuations, exponents), and it *executes* the unit
//! conversion statements that MATPOWER's distribution cases append (ohm → p.u. for branch
//! `r`/`x`, kW → MW for bus `Pd`/`Qd`). Any other statement is an error: skipping a
//! statement would silently change the data.
//!
//! The lexer and the expression evaluator are [`super::expr`]; this module reads the
//! statements and the matrices (`Reader`); `rows` turns matrix rows into validated
//! bus, generator and branch rows; `error` holds the error and its kinds, `names`
//! MATPOWER's column-name constants.

use std::collections::HashMap;

use thiserror::Error;

use super::expr::{self, ExprError, Parser, Tok};
use super::{BranchRow, BusRow, BusType, Case, GenRow};

mod error;
mod names;
mod rows;

pub use error::{ParseError, ParseErrorKind};
use names::{idx_value, IDX_BRCH, IDX_BUS, IDX_GEN};

/// Largest magnitude of a bus load, shunt or generator output, in multiples of
/// `baseMVA`: beyond it a power flow cannot mean anything (1e4 p.u. is 100 GW on a
/// 10 MVA base).
pub const MAX_POWER_PU: f64 = 1e4;

/// Largest bus number accepted (bus numbers are exact integers well below it).
const MAX_BUS_NUMBER: f64 = u32::MAX as f64;

/// Minimum widths of the matrices (MATPOWER's required columns).
const MIN_COLUMNS: [(&str, usize); 4] = [("bus", 13), ("gen", 10), ("branch", 11), ("gencost", 4)];

/// A matrix block as read: rows of numbers with the line of each row.
#[derive(Debug, Default)]
struct Matrix {
    /// Line of `mpc.FIELD = [`.
    open_line: usize,
    rows: Vec<Vec<f64>>,
    lines: Vec<usize>,
}

/// What the reader has seen so far.
#[derive(Default)]
struct Reader {
    file: String,
    name: Option<String>,
    base_mva: Option<f64>,
    matrices: HashMap<String, Matrix>,
    /// Variables defined by the conversion statements (Vbase, Sbase) and `idx_*` constants.
    vars: HashMap<String, f64>,
}

/// Parses the text of a MATPOWER case file.
///
/// `file` names the source in error messages. Bus `Pd`/`Qd` end in MW/MVAr and branch
/// `r`/`x` in p.u. on `baseMVA` exactly when the file's own statements say so.
pub fn parse_matpower(text: &str, file: &str) -> Result<Case, ParseError> {
    let mut reader = Reader {
        file: file.to_string(),
        ..Reader::default()
    };
    let lines = logical_lines(text);
    let mut i = 0;
    while i < lines.len() {
        let (line_no, stmt) = (lines[i].0, lines[i].1.trim());
        i += 1;
        if stmt.is_empty() {
            continue;
        }
        if let Some((field, rest)) = matrix_opening(stmt) {
            i = reader.read_matrix(&lines, i, line_no, field, rest)?;
        } else {
            for part in stmt.split(';').map(str::trim).filter(|p| !p.is_empty()) {
                reader.statement(line_no, part)?;
            }
        }
    }
    reader.finish(file)
}

/// Splits text into (line number, code) with comments removed and `...` continuations
/// joined onto the line where the statement starts.
fn logical_lines(text: &str) -> Vec<(usize, String)> {
    let mut out: Vec<(usize, String)> = Vec::new();
    let mut continuing = false;
    for (idx, raw) in text.lines().enumerate() {
        let code = raw.split('%').next().unwrap_or("");
        let (code, continues) = match code.trim_end().strip_suffix("...") {
            Some(head) => (head.to_string(), true),
            None => (code.to_string(), false),
        };
        match out.last_mut() {
            Some(last) if continuing => {
                last.1.push(' ');
                last.1.push_str(&code);
            }
            _ => out.push((idx + 1, code)),
        }
        continuing = continues;
    }
    out
}

/// Recognises `mpc.FIELD = [rest`, returning FIELD and the text after `[`.
fn matrix_opening(stmt: &str) -> Option<(&str, &str)> {
    let rest = stmt.strip_prefix("mpc.")?;
    let (lhs, rhs) = rest.split_once('=')?;
    let field = lhs.trim();
    if field.is_empty() || !field.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return None;
    }
    let rhs = rhs.trim_start().strip_prefix('[')?;
    Some((field, rhs))
}

impl expr::Env for Reader {
    fn var(&self, name: &str) -> Option<f64> {
        self.vars.get(name).copied()
    }
    fn base_mva(&self) -> Option<f64> {
        self.base_mva
    }
    fn table(&self, field: &str) -> Option<&[Vec<f64>]> {
        self.matrices
            .get(field)
            .filter(|m| !m.rows.is_empty())
            .map(|m| m.rows.as_slice())
    }
}

impl Reader {
    fn err(&self, line: Option<usize>, kind: ParseErrorKind) -> ParseError {
        ParseError {
            file: self.file.clone(),
            line,
            kind,
        }
    }

    /// Reads a matrix block whose opening line is `open_line`; returns the index of the
    /// next logical line after the block.
    fn read_matrix(
        &mut self,
        lines: &[(usize, String)],
        mut next: usize,
        open_line: usize,
        field: &str,
        first: &str,
    ) -> Result<usize, ParseError> {
        let Some(&(_, min_cols)) = MIN_COLUMNS.iter().find(|(f, _)| *f == field) else {
            return Err(self.err(
                Some(open_line),
                ParseErrorKind::UnrecognisedStatement(format!("mpc.{field} = [")),
            ));
        };
        if self.matrices.contains_key(field) {
            return Err(self.err(Some(open_line), ParseErrorKind::Duplicate(field.into())));
        }
        let mut matrix = Matrix {
            open_line,
            ..Matrix::default()
        };
        let (mut line_no, mut text) = (open_line, first.to_string());
        loop {
            let (body, closed) = match text.split_once(']') {
                Some((body, tail)) => {
                    let tail = tail.trim();
                    if !(tail.is_empty() || tail == ";") {
                        return Err(
                            self.err(Some(line_no), ParseErrorKind::TrailingText(tail.into()))
                        );
                    }
                    (body.to_string(), true)
                }
                None => (text.clone(), false),
            };
            for row_text in body.split(';') {
                let row = self.parse_row(line_no, field, row_text)?;
                if !row.is_empty() {
                    self.check_width(line_no, field, &matrix, min_cols, row.len())?;
                    matrix.rows.push(row);
                    matrix.lines.push(line_no);
                }
            }
            if closed {
                break;
            }
            let Some((l, t)) = lines.get(next) else {
                return Err(self.err(
                    Some(open_line),
                    ParseErrorKind::UnclosedMatrix(field.into()),
                ));
            };
            (line_no, text) = (*l, t.clone());
            next += 1;
        }
        // Checks that no unit-conversion statement can change (signs, finiteness, types)
        // run here, so they name the row even when a later statement uses the value.
        for (r, &l) in matrix.rows.iter().zip(&matrix.lines) {
            match field {
                "bus" => {
                    self.bus_row(r, l)?;
                }
                "gen" => {
                    self.gen_row(r, l)?;
                }
                "branch" => {
                    self.branch_row(r, l)?;
                }
                _ => {}
            }
        }
        self.matrices.insert(field.to_string(), matrix);
        Ok(next)
    }

    fn parse_row(&self, line: usize, field: &str, text: &str) -> Result<Vec<f64>, ParseError> {
        text.split(|c: char| c.is_whitespace() || c == ',')
            .filter(|t| !t.is_empty())
            .map(|token| match token.parse::<f64>() {
                Ok(v) if !v.is_nan() => Ok(v),
                _ => Err(self.err(
                    Some(line),
                    ParseErrorKind::BadNumber {
                        field: field.into(),
                        token: token.into(),
                    },
                )),
            })
            .collect()
    }

    fn check_width(
        &self,
        line: usize,
        field: &str,
        matrix: &Matrix,
        min_cols: usize,
        found: usize,
    ) -> Result<(), ParseError> {
        let expected = matrix.rows.first().map_or(min_cols, Vec::len);
        if found < min_cols || (!matrix.rows.is_empty() && found != expected) {
            return Err(self.err(
                Some(line),
                ParseErrorKind::ColumnCount {
                    field: field.into(),
                    expected,
                    found,
                },
            ));
        }
        Ok(())
    }

    /// Executes one non-matrix statement, or rejects it.
    fn statement(&mut self, line: usize, stmt: &str) -> Result<(), ParseError> {
        let compact: String = stmt.chars().filter(|c| !c.is_whitespace()).collect();
        let compact = compact.strip_suffix(';').unwrap_or(&compact).to_string();
        let unrecognised = || {
            self.err(
                Some(line),
                ParseErrorKind::UnrecognisedStatement(stmt.into()),
            )
        };

        if let Some(name) = stmt.strip_prefix("function") {
            let name = name.split('=').nth(1).unwrap_or("").trim();
            self.name = Some(name.to_string()).filter(|n| !n.is_empty());
            return Ok(());
        }
        if let Some(v) = compact.strip_prefix("mpc.version=") {
            let v = v.trim_matches(|c| c == '\'' || c == '"');
            return if v == "2" {
                Ok(())
            } else {
                Err(self.err(Some(line), ParseErrorKind::BadVersion(v.into())))
            };
        }
        if compact == "define_constants" {
            for canon in [&IDX_BUS[..], &IDX_GEN, &IDX_BRCH] {
                for (col, name) in canon.iter().enumerate() {
                    self.vars.insert((*name).to_string(), idx_value(canon, col));
                }
            }
            return Ok(());
        }
        if let Some(lhs) = compact.strip_prefix('[') {
            let (names, func) = lhs.split_once("]=").ok_or_else(unrecognised)?;
            let canon: &[&str] = match func {
                "idx_bus" => &IDX_BUS,
                "idx_brch" => &IDX_BRCH,
                "idx_gen" => &IDX_GEN,
                _ => return Err(unrecognised()),
            };
            let names: Vec<&str> = names.split(',').collect();
            if names.len() > canon.len() || names.iter().zip(canon).any(|(a, b)| a != b) {
                return Err(unrecognised());
            }
            for (col, name) in names.iter().enumerate() {
                self.vars.insert((*name).to_string(), idx_value(canon, col));
            }
            return Ok(());
        }
        self.assign(line, stmt)
    }

    /// Executes `NAME = expr`, `mpc.baseMVA = expr` or `mpc.TABLE(:, cols) = expr`.
    fn assign(&mut self, line: usize, stmt: &str) -> Result<(), ParseError> {
        let text = stmt.trim().trim_end_matches(';').trim_end();
        let unrecognised = || {
            self.err(
                Some(line),
                ParseErrorKind::UnrecognisedStatement(text.into()),
            )
        };
        let toks = expr::lex(text).map_err(|_| unrecognised())?;
        let Some(eq) = toks.iter().position(|t| *t == Tok::Op("=")) else {
            return Err(unrecognised());
        };
        let (lhs, rhs) = (&toks[..eq], &toks[eq + 1..]);
        let fail = |e: ExprError| match e {
            ExprError::Undefined(name) => self.err(Some(line), ParseErrorKind::Undefined(name)),
            ExprError::Invalid(reason) => self.err(
                Some(line),
                ParseErrorKind::Statement {
                    text: text.into(),
                    reason,
                },
            ),
        };
        let eval = |toks: &[Tok]| -> Result<expr::Val, ParseError> {
            let mut p = Parser::new(toks, self);
            let v = p.expr().map_err(fail)?;
            if !p.at_end() {
                return Err(unrecognised());
            }
            Ok(v)
        };
        let scalar = |v: &expr::Val| -> Result<f64, ParseError> {
            if !v.is_scalar() {
                return Err(fail(ExprError::Invalid(format!(
                    "the right-hand side is {}×{}, a scalar is needed",
                    v.rows, v.cols
                ))));
            }
            Ok(v.data[0])
        };
        match lhs {
            [Tok::Id(name)] if name != "mpc" => {
                let v = scalar(&eval(rhs)?)?;
                if !v.is_finite() {
                    return Err(fail(ExprError::Invalid(format!("`{name}` would be {v}"))));
                }
                self.vars.insert(name.clone(), v);
                Ok(())
            }
            [Tok::Id(m), Tok::Op("."), Tok::Id(f)] if m == "mpc" && f == "baseMVA" => {
                if self.base_mva.is_some() {
                    return Err(self.err(Some(line), ParseErrorKind::Duplicate("baseMVA".into())));
                }
                let v = scalar(&eval(rhs)?)?;
                if !(v.is_finite() && v > 0.0) {
                    return Err(self.err(
                        Some(line),
                        ParseErrorKind::BadScalar {
                            field: "baseMVA",
                            value: v,
                            rule: "must be a positive, finite number (the system base, MVA)",
                        },
                    ));
                }
                self.base_mva = Some(v);
                Ok(())
            }
            [Tok::Id(m), ..] if m == "mpc" => {
                let mut p = Parser::new(lhs, self);
                let target = p.table_ref().map_err(fail)?;
                if !p.at_end() {
                    return Err(unrecognised());
                }
                if target.row.is_some() {
                    return Err(fail(ExprError::Invalid(
                        "only whole columns `mpc.TABLE(:, cols)` can be assigned".into(),
                    )));
                }
                let v = eval(rhs)?;
                let n_rows = self.matrices[&target.field].rows.len();
                let fits = |got: usize, want: usize| got == want || got == 1;
                if !(fits(v.rows, n_rows) && fits(v.cols, target.cols.len())) {
                    return Err(fail(ExprError::Invalid(format!(
                        "the right-hand side is {}×{}, the target is {}×{}",
                        v.rows,
                        v.cols,
                        n_rows,
                        target.cols.len()
                    ))));
                }
                let m = &self.matrices[&target.field];
                for r in 0..n_rows {
                    for (k, &c) in target.cols.iter().enumerate() {
                        let x = v.at(r, k);
                        if !x.is_finite() {
                            return Err(fail(ExprError::Invalid(format!(
                                "it gives {x} in column {} of the row on line {}",
                                c + 1,
                                m.lines[r]
                            ))));
                        }
                    }
                }
                let m = self.matrices.get_mut(&target.field).expect("checked above");
                for (r, row) in m.rows.iter_mut().enumerate() {
                    for (k, &c) in target.cols.iter().enumerate() {
                        row[c] = v.at(r, k);
                    }
                }
                Ok(())
            }
            _ => Err(unrecognised()),
        }
    }

    /// Turns the raw matrices into a typed, cross-checked [`Case`].
    fn finish(mut self, file: &str) -> Result<Case, ParseError> {
        let base_mva = self
            .base_mva
            .ok_or_else(|| self.err(None, ParseErrorKind::Missing("baseMVA")))?;
        let bus_m = self.take("bus")?;
        let branch_m = self.take("branch")?;
        let gen_m = self.matrices.remove("gen").unwrap_or_default();
        let gencost = self.matrices.remove("gencost").unwrap_or_default().rows;

        let bus = bus_m
            .rows
            .iter()
            .zip(&bus_m.lines)
            .map(|(r, &line)| {
                for (col, name) in [(2, "PD"), (3, "QD"), (4, "GS"), (5, "BS")] {
                    self.check_power(line, "bus", col + 1, name, r[col], base_mva)?;
                }
                self.bus_row(r, line)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut first_line: HashMap<usize, usize> = HashMap::new();
        for b in &bus {
            if let Some(&first) = first_line.get(&b.number) {
                return Err(self.err(
                    Some(b.line),
                    ParseErrorKind::DuplicateBus {
                        number: b.number,
                        first_line: first,
                    },
                ));
            }
            first_line.insert(b.number, b.line);
        }
        if !bus.iter().any(|b| b.kind == BusType::Ref) {
            return Err(self.err(Some(bus_m.open_line), ParseErrorKind::NoSlack));
        }
        let known = |field: &'static str, number: usize, line: usize| {
            if first_line.contains_key(&number) {
                Ok(())
            } else {
                Err(self.err(Some(line), ParseErrorKind::DanglingBus { field, number }))
            }
        };
        let mut gen = Vec::with_capacity(gen_m.rows.len());
        for (r, &line) in gen_m.rows.iter().zip(&gen_m.lines) {
            for (col, name) in [(1, "PG"), (2, "QG")] {
                self.check_power(line, "gen", col + 1, name, r[col], base_mva)?;
            }
            let g = self.gen_row(r, line)?;
            known("gen", g.bus, line)?;
            gen.push(g);
        }
        let mut branch = Vec::with_capacity(branch_m.rows.len());
        for (r, &line) in branch_m.rows.iter().zip(&branch_m.lines) {
            let br = self.branch_row(r, line)?;
            known("branch", br.from, line)?;
            known("branch", br.to, line)?;
            branch.push(br);
        }
        let name = self.name.take().unwrap_or_else(|| {
            std::path::Path::new(file)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| file.to_string())
        });
        Ok(Case {
            name,
            source: file.to_string(),
            base_mva,
            bus,
            gen,
            branch,
            gencost,
        })
    }

    fn take(&mut self, field: &'static str) -> Result<Matrix, ParseError> {
        match self.matrices.remove(field) {
            Some(m) if !m.rows.is_empty() => Ok(m),
            Some(m) => Err(self.err(Some(m.open_line), ParseErrorKind::Empty(field))),
            None => Err(self.err(None, ParseErrorKind::Missing(field))),
        }
    }
}
