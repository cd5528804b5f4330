//! The MATPOWER reader: syntax variants, the unit-conversion statements, and an error
//! naming the line for every kind of malformed input.

use vvc::case::{load_case, parse_matpower, BusType, ParseError, ParseErrorKind};

/// A 3-bus case in engineering units with the distribution cases' conversion statements.
const SMALL: &str = "function mpc = small
mpc.version = '2';
mpc.baseMVA = 10;
mpc.bus = [ % kW and kvar
\t1\t3\t0\t0\t0\t0\t1\t1\t0\t12.66\t1\t1\t1;
\t2\t1\t100\t60\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;
\t3\t1\t90\t40\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;
];
mpc.gen = [
\t1\t0\t0\t10\t-10\t1\t100\t1\t10\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0;
];
mpc.branch = [
\t1\t2\t0.0922\t0.0470\t0\t0\t0\t0\t0\t0\t1\t-360\t360;
\t2\t3\t0.4930\t0.2511\t0\t0\t0\t0\t0\t0\t1\t-360\t360;
];
[PQ, PV, REF, NONE, BUS_I, BUS_TYPE, PD, QD, GS, BS, BUS_AREA, VM, ...
    VA, BASE_KV, ZONE, VMAX, VMIN, LAM_P, LAM_Q, MU_VMAX, MU_VMIN] = idx_bus;
[F_BUS, T_BUS, BR_R, BR_X, BR_B, RATE_A, RATE_B, RATE_C, ...
    TAP, SHIFT, BR_STATUS, PF, QF, PT, QT, MU_SF, MU_ST, ...
    ANGMIN, ANGMAX, MU_ANGMIN, MU_ANGMAX] = idx_brch;
Vbase = mpc.bus(1, BASE_KV) * 1e3;      %% in Volts
Sbase = mpc.baseMVA * 1e6;              %% in VA
mpc.branch(:, [BR_R BR_X]) = mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase);
mpc.bus(:, [PD, QD]) = mpc.bus(:, [PD, QD]) / 1e3;
";

fn err(text: &str) -> ParseError {
    parse_matpower(text, "bad.m").expect_err("input is malformed")
}

/// Replaces the `n`-th (1-based) line of SMALL.
fn with_line(n: usize, new: &str) -> String {
    SMALL
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == n {
                new.to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn applies_the_unit_conversions() {
    let case = parse_matpower(SMALL, "small.m").unwrap();
    assert_eq!(case.name, "small");
    assert_eq!(case.base_mva, 10.0);
    assert_eq!(case.bus[1].pd_mw, 0.1);
    assert!((case.bus[2].qd_mvar - 0.04).abs() < 1e-15);
    let zbase = (12.66e3f64).powi(2) / 10e6;
    assert!((case.branch[1].r_pu - 0.4930 / zbase).abs() < 1e-15);
    assert_eq!(case.bus[0].kind, BusType::Ref);
    assert_eq!(case.branch[0].ratio, 1.0);
    assert_eq!(case.bus[2].line, 7);
}

#[test]
fn accepts_matlab_syntax_variants() {
    // Blocks in another order, commas and spaces, two rows on a line, a missing final
    // `;`, exponents, a continuation inside a row, a one-line matrix.
    let text = "mpc.baseMVA = 1e1;
mpc.branch = [1, 2, 9.22e-2 0.0470 0 0 0 0 0 0 1 -360 360; 2 3 0.4930 ...
  0.2511 0 0 0 0 0 0 1 -360 360
];
mpc.gencost = [2 0 0 3 0 20 0];
mpc.bus = [
  1 3 0 0 0 0 1 1 0 12.66 1 1 1
  2 1 0.1 0.06 0 0 1 1 0 12.66 1 1.1 0.9; 3 1 0.09 0.04 0 0 1 1 0 12.66 1 1.1 0.9 ];
mpc.version = \"2\";
";
    let case = parse_matpower(text, "variants.m").unwrap();
    assert_eq!(case.bus.len(), 3);
    assert_eq!(case.branch.len(), 2);
    assert_eq!(case.branch[0].r_pu, 0.0922);
    assert_eq!(case.branch[1].x_pu, 0.2511);
    assert_eq!(case.gencost, vec![vec![2.0, 0.0, 0.0, 3.0, 0.0, 20.0, 0.0]]);
    assert_eq!(case.name, "variants");
}

#[test]
fn embedded_cases_parse_and_non_ascii_comments_are_fine() {
    for name in vvc::case::embedded_case_names() {
        let case = load_case(name).unwrap();
        assert!(
            case.bus.len() >= 33 && case.gen.len() == 1 && case.gencost.len() == 1,
            "{name}"
        );
    }
}

#[test]
fn unrecognised_statement_names_line_and_text() {
    let e = err(&with_line(16, "plot(mpc.bus(:, PD) * 2);"));
    assert_eq!(e.line, Some(16));
    assert!(
        matches!(e.kind, ParseErrorKind::UnrecognisedStatement(ref s) if s.contains("* 2")),
        "{e}"
    );
    assert!(
        e.to_string()
            .starts_with("bad.m:16: unrecognised statement"),
        "{e}"
    );
    let e = err(&format!("{SMALL}mpc.bus_name = {{'a'}};\n"));
    assert_eq!(e.line, Some(25));
    let e = err(&with_line(9, "mpc.areas = ["));
    assert_eq!(e.line, Some(9));
}

#[test]
fn unclosed_matrix_names_its_opening_line() {
    let text: String = SMALL.lines().take(14).collect::<Vec<_>>().join("\n");
    let e = err(&text);
    assert_eq!(
        (e.line, e.kind.clone()),
        (Some(12), ParseErrorKind::UnclosedMatrix("branch".into()))
    );
}

#[test]
fn wrong_column_count_names_the_row() {
    let e = err(&with_line(
        6,
        "\t2\t1\t100\t60\t0\t0\t1\t1\t0\t12.66\t1\t1.1;",
    ));
    assert_eq!(e.line, Some(6));
    assert!(
        matches!(
            e.kind,
            ParseErrorKind::ColumnCount {
                expected: 13,
                found: 12,
                ..
            }
        ),
        "{e}"
    );
    let e = err(&with_line(
        14,
        "\t2\t3\t0.4930\t0.2511\t0\t0\t0\t0\t0\t0\t1\t-360;",
    ));
    assert!(
        matches!(
            e.kind,
            ParseErrorKind::ColumnCount {
                expected: 13,
                found: 12,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(e.line, Some(14));
}

#[test]
fn non_numeric_token_names_line_and_token() {
    let e = err(&with_line(
        7,
        "\t3\t1\t90\tforty\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
    ));
    assert_eq!(e.line, Some(7));
    assert_eq!(
        e.kind,
        ParseErrorKind::BadNumber {
            field: "bus".into(),
            token: "forty".into()
        }
    );
}

#[test]
fn missing_required_fields_are_named() {
    let drop = |from: usize, to: usize| -> String {
        SMALL
            .lines()
            .enumerate()
            .filter(|(i, _)| !(from..=to).contains(&(i + 1)))
            .map(|(_, l)| l)
            .collect::<Vec<_>>()
            .join("\n")
    };
    // Without the conversion statements, which need mpc.bus/baseMVA themselves.
    let core = |s: String| {
        s.lines()
            .take_while(|l| !l.starts_with("[PQ"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(
        err(&core(drop(3, 3))).kind,
        ParseErrorKind::Missing("baseMVA")
    );
    assert_eq!(err(&core(drop(4, 8))).kind, ParseErrorKind::Missing("bus"));
    assert_eq!(
        err(&core(drop(12, 15))).kind,
        ParseErrorKind::Missing("branch")
    );
    // A conversion statement whose matrix is missing names its own line.
    let e = err(&drop(4, 8));
    assert_eq!(e.kind, ParseErrorKind::Undefined("mpc.bus".into()));
    assert_eq!(
        e.line,
        Some(16),
        "the Vbase statement, five lines up once the bus block is gone"
    );
}

#[test]
fn duplicate_and_dangling_buses_and_missing_slack() {
    let e = err(&with_line(
        7,
        "\t2\t1\t90\t40\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
    ));
    assert_eq!(e.line, Some(7));
    assert_eq!(
        e.kind,
        ParseErrorKind::DuplicateBus {
            number: 2,
            first_line: 6
        }
    );
    let e = err(&with_line(
        14,
        "\t2\t4\t0.4930\t0.2511\t0\t0\t0\t0\t0\t0\t1\t-360\t360;",
    ));
    assert_eq!(e.line, Some(14));
    assert_eq!(
        e.kind,
        ParseErrorKind::DanglingBus {
            field: "branch",
            number: 4
        }
    );
    let e = err(&with_line(
        10,
        "\t7\t0\t0\t10\t-10\t1\t100\t1\t10\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0;",
    ));
    assert_eq!(
        (e.line, e.kind),
        (
            Some(10),
            ParseErrorKind::DanglingBus {
                field: "gen",
                number: 7
            }
        )
    );
    let e = err(&with_line(
        5,
        "\t1\t1\t0\t0\t0\t0\t1\t1\t0\t12.66\t1\t1\t1;",
    ));
    assert_eq!((e.line, e.kind), (Some(4), ParseErrorKind::NoSlack));
}

#[test]
fn version_duplicates_and_bad_values() {
    let e = err(&with_line(2, "mpc.version = '1';"));
    assert_eq!(
        (e.line, e.kind),
        (Some(2), ParseErrorKind::BadVersion("1".into()))
    );
    let e = err(&format!("{SMALL}mpc.baseMVA = 100;\n"));
    assert_eq!(
        (e.line, e.kind),
        (Some(25), ParseErrorKind::Duplicate("baseMVA".into()))
    );
    let e = err(&with_line(
        6,
        "\t2\t7\t100\t60\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
    ));
    assert_eq!(e.line, Some(6));
    assert!(
        matches!(
            e.kind,
            ParseErrorKind::BadValue {
                column: 2,
                value: 7.0,
                ..
            }
        ),
        "{e}"
    );
    let e = err(&with_line(
        6,
        "\t2.5\t1\t100\t60\t0\t0\t1\t1\t0\t12.66\t1\t1.1\t0.9;",
    ));
    assert!(
        matches!(e.kind, ParseErrorKind::BadValue { column: 1, .. }),
        "{e}"
    );
    let e = err(&with_line(
        13,
        "\t1\t2\t0.0922\t0.0470\t0\t0\t0\t0\t0\t0\t1\t-360\t360; ] 5",
    ));
    assert_eq!(e.line, Some(13));
}
