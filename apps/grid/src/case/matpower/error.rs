//! What can be wrong in a MATPOWER file: the error and its kinds.

use super::*;

/// A MATPOWER file could not be read; carries the file, the 1-based line and what is wrong.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{file}{}: {kind}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct ParseError {
    /// The file (or `<embedded>/NAME.m`).
    pub file: String,
    /// 1-based line of the offending text, when the problem has one.
    pub line: Option<usize>,
    /// What is wrong.
    pub kind: ParseErrorKind,
}

/// The kinds of [`ParseError`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParseErrorKind {
    /// A statement that is none of the recognised forms.
    #[error("unrecognised statement `{0}` (understood: mpc.version, the bus/gen/branch/gencost matrices, idx_bus/idx_gen/idx_brch/define_constants, and assignments `name = …`, `mpc.baseMVA = …`, `mpc.TABLE(:, cols) = …` of element-wise arithmetic on scalars and columns)")]
    UnrecognisedStatement(String),
    /// A matrix block opened on this line never closes with `]`.
    #[error("matrix `mpc.{0}` opened here is never closed with `]`")]
    UnclosedMatrix(String),
    /// A matrix row has the wrong number of columns.
    #[error("row of `mpc.{field}` has {found} columns, expected {expected}")]
    ColumnCount {
        /// The matrix.
        field: String,
        /// Columns required (the minimum, or the width of the block's first row).
        expected: usize,
        /// Columns found.
        found: usize,
    },
    /// A token inside a matrix is not a number.
    #[error("`{token}` in `mpc.{field}` is not a number")]
    BadNumber {
        /// The matrix.
        field: String,
        /// The offending token.
        token: String,
    },
    /// A cell holds a value its column does not allow.
    #[error("`mpc.{field}` column {column} ({name}) has invalid value {value:?}: {rule}")]
    BadValue {
        /// The matrix.
        field: String,
        /// 1-based column.
        column: usize,
        /// Column name.
        name: &'static str,
        /// The value.
        value: f64,
        /// What the column allows.
        rule: &'static str,
    },
    /// A scalar field holds a value it does not allow.
    #[error("`mpc.{field} = {value:?}` is invalid: {rule}")]
    BadScalar {
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
        /// What the field allows.
        rule: &'static str,
    },
    /// A recognised statement that cannot be executed (sizes, indices, non-finite results).
    #[error("cannot execute `{text}`: {reason}")]
    Statement {
        /// The statement.
        text: String,
        /// Why.
        reason: String,
    },
    /// A required matrix is present but has no rows.
    #[error("`mpc.{0}` is empty (a case needs at least one row)")]
    Empty(&'static str),
    /// Text after the closing `]` of a matrix.
    #[error("unexpected text `{0}` after the closing `]`")]
    TrailingText(String),
    /// A required field is absent.
    #[error("missing `mpc.{0}`")]
    Missing(&'static str),
    /// A field is assigned twice.
    #[error("`mpc.{0}` is defined twice")]
    Duplicate(String),
    /// `mpc.version` other than `'2'`.
    #[error("unsupported case format version `{0}` (only '2')")]
    BadVersion(String),
    /// A conversion statement uses a variable or matrix not defined before it.
    #[error("`{0}` is used before it is defined")]
    Undefined(String),
    /// A bus number appears in two rows.
    #[error("bus number {number} is defined twice (first on line {first_line})")]
    DuplicateBus {
        /// The bus number.
        number: usize,
        /// Line of its first definition.
        first_line: usize,
    },
    /// A generator or branch names a bus that `mpc.bus` does not define.
    #[error("`mpc.{field}` refers to bus {number}, which `mpc.bus` does not define")]
    DanglingBus {
        /// The matrix that refers to it.
        field: &'static str,
        /// The missing bus number.
        number: usize,
    },
    /// No bus has type 3 (reference).
    #[error("no slack bus: no row of `mpc.bus` has type 3")]
    NoSlack,
}
