//! The `t,x,y,z` CSV: round trips exactly, carries other columns through, names the line of
//! every malformed row, and never panics.

use deskew::CsvError;
use deskew::scan_csv::parse;
use proptest::prelude::*;
use slam_core::Timestamp;

#[test]
fn parses_reorders_and_writes_back() {
    let text = "# a comment\n\nx, T ,intensity,y,z\r\n1.5,0.000000001,7,-2,3e2\n\n-0,12.25,8,4,5\n";
    let scan = parse(text).unwrap();
    assert_eq!(scan.len(), 2);
    assert_eq!(scan.lines, vec![4, 6]);
    assert_eq!(scan.times, vec![Timestamp::from_nanos(1), Timestamp::from_nanos(12_250_000_000)]);
    assert_eq!(scan.points, vec![[1.5, -2.0, 300.0], [-0.0, 4.0, 5.0]]);
    let out = scan.write(&[[0.1, 0.2, 0.3], [1e-7, -2.5, 1e20]]);
    assert_eq!(
        out,
        "x, T ,intensity,y,z\n0.1,0.000000001,7,0.2,0.3\n0.0000001,12.25,8,-2.5,100000000000000000000\n"
    );
    let again = parse(&out).unwrap();
    assert_eq!(again.points, vec![[0.1, 0.2, 0.3], [1e-7, -2.5, 1e20]]);
    assert_eq!(again.times, scan.times);
}

#[test]
fn malformed_input_names_the_line_and_value() {
    let cases: &[(&str, CsvError)] = &[
        ("", CsvError::NoHeader),
        ("# only\n\n", CsvError::NoHeader),
        ("x,y,z\n1,2,3\n", CsvError::MissingTimes { line: 1 }),
        ("t,x,y\n0,1,2\n", CsvError::MissingColumn { line: 1, name: "z" }),
        ("t,x,y,z,x\n", CsvError::DuplicateColumn { line: 1, name: "x".into() }),
        ("t,x,y,z\n", CsvError::NoPoints),
        ("t,x,y,z\n0,1,2,3\n0,1,2\n", CsvError::FieldCount { line: 3, expected: 4, found: 3 }),
        ("t,x,y,z\n0,1,abc,3\n", CsvError::BadNumber { line: 2, column: "y", text: "abc".into() }),
        ("t,x,y,z\n0,1,2,NaN\n", CsvError::NonFinite { line: 2, column: "z", text: "NaN".into() }),
        (
            "t,x,y,z\n\n0,inf,2,3\n",
            CsvError::NonFinite { line: 3, column: "x", text: "inf".into() },
        ),
    ];
    for (text, expected) in cases {
        assert_eq!(parse(text).as_ref().err(), Some(expected), "{text:?}");
    }
    let err = parse("t,x,y,z\n1.2.3,1,2,3\n").unwrap_err();
    assert!(matches!(&err, CsvError::BadTime { line: 2, text, .. } if text == "1.2.3"), "{err:?}");
    assert!(err.to_string().starts_with("line 2: column t = `1.2.3`"), "{err}");
    let err = parse("x,y,z\n1,2,3\n").unwrap_err().to_string();
    assert!(err.contains("no per-point timestamps"), "{err}");
}

fn coordinate() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e4..1e4f64,
        (-300i32..300).prop_map(|e| 1.234_567_890_123 * 10f64.powi(e)),
        Just(0.0),
        Just(-0.0)
    ]
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(256))]

    #[test]
    fn round_trips_bit_for_bit(
        rows in proptest::collection::vec((0i64..4_000_000_000_000_000_000, coordinate(), coordinate(), coordinate()), 1..50),
    ) {
        let mut text = String::from("t,x,y,z\n");
        for (ns, x, y, z) in &rows {
            text.push_str(&format!("{},{x},{y},{z}\n", Timestamp::from_nanos(*ns)));
        }
        let scan = parse(&text).unwrap();
        prop_assert_eq!(scan.len(), rows.len());
        for (k, (ns, x, y, z)) in rows.iter().enumerate() {
            prop_assert_eq!(scan.times[k], Timestamp::from_nanos(*ns));
            prop_assert_eq!(scan.points[k].map(f64::to_bits), [*x, *y, *z].map(f64::to_bits));
        }
        let written = scan.write(&scan.points);
        prop_assert_eq!(&written, &text);
    }

    #[test]
    fn a_corrupted_row_is_named(
        n in 2usize..30, bad in 0usize..30, junk in "[a-zA-Z;:][a-zA-Z#;: ]{0,5}|,|,,", column in 0usize..4,
    ) {
        let bad = bad % n;
        let mut lines = vec!["t,x,y,z".to_owned()];
        for k in 0..n {
            let mut fields = [format!("{}.5", k), "1".into(), "2".into(), "3".into()];
            if k == bad {
                fields[column] = junk.clone();
            }
            lines.push(fields.join(","));
        }
        let text = lines.join("\n");
        let line = bad + 2;
        match parse(&text) {
            Err(CsvError::FieldCount { line: l, .. } | CsvError::BadNumber { line: l, .. } | CsvError::NonFinite { line: l, .. } | CsvError::BadTime { line: l, .. }) => prop_assert_eq!(l, line),
            Ok(scan) => {
                // Junk starting with '#' after a comma is still a field; only whole-line comments are skipped.
                prop_assert!(false, "parsed {:?}", scan.points);
            }
            Err(other) => prop_assert!(false, "{other:?}"),
        }
    }

    #[test]
    fn never_panics(text in "(?s).{0,300}", header in any::<bool>()) {
        let text = if header { format!("t,x,y,z\n{text}") } else { text };
        if let Ok(scan) = parse(&text) {
            let out = scan.write(&scan.points);
            let again = parse(&out).unwrap();
            prop_assert_eq!(again.points.len(), scan.points.len());
        }
    }
}
