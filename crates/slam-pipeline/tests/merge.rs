//! The merge of several streams: time order, stability for equal times, errors.

mod common;

use common::*;
use slam_core::{Se2, SensorEvent};
use slam_pipeline::merge_streams;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("source broke")]
struct Broke;

fn odo(t: f64, tag: f64) -> Result<SensorEvent, Broke> {
    Ok(odometry_event(secs(t), Se2::new(tag, 0.0, 0.0)))
}

fn tag(e: &SensorEvent) -> f64 {
    match e {
        SensorEvent::Odometry(o) => o.odom_from_base.translation().x,
        SensorEvent::Scan(_) => -1.0,
        _ => -2.0,
    }
}

#[test]
fn events_come_out_in_time_order_and_ties_in_stream_order() {
    let a = vec![odo(0.0, 1.0), odo(1.0, 2.0), odo(1.0, 3.0), odo(3.0, 4.0)];
    let b = vec![odo(0.5, 10.0), odo(1.0, 11.0), odo(2.0, 12.0)];
    let c = vec![odo(1.0, 20.0)];
    let merged: Vec<f64> = merge_streams([a.into_iter(), b.into_iter(), c.into_iter()])
        .map(|e| tag(&e.expect("ok")))
        .collect();
    assert_eq!(merged, vec![1.0, 10.0, 2.0, 3.0, 11.0, 20.0, 12.0, 4.0]);
}

#[test]
fn an_event_back_in_time_names_its_stream_and_the_merge_goes_on() {
    let a = vec![odo(0.0, 1.0), odo(2.0, 2.0)];
    let b = vec![odo(1.0, 10.0), odo(0.5, 11.0), odo(3.0, 12.0)];
    let out: Vec<_> = merge_streams([a.into_iter(), b.into_iter()]).collect();
    assert_eq!(out.len(), 5);
    let err = out.iter().find_map(|e| e.as_ref().err()).expect("one error");
    assert_eq!(err.stream, 1);
    assert!(err.to_string().contains("stream 1"), "{err}");
    let ok: Vec<f64> = out.iter().filter_map(|e| e.as_ref().ok()).map(tag).collect();
    assert_eq!(ok, vec![1.0, 10.0, 2.0, 12.0]);
}

#[test]
fn a_source_error_is_passed_on() {
    let a = vec![odo(0.0, 1.0), Err(Broke), odo(2.0, 2.0)];
    let out: Vec<_> = merge_streams([a.into_iter()]).collect();
    assert_eq!(out.len(), 3);
    assert!(out[1].is_err());
    assert!(out[1].as_ref().expect_err("err").to_string().contains("source broke"));
}

#[test]
fn no_streams_and_empty_streams_give_nothing() {
    let none: Vec<std::vec::IntoIter<Result<SensorEvent, Broke>>> = Vec::new();
    assert_eq!(merge_streams(none).count(), 0);
    let empty: Vec<Result<SensorEvent, Broke>> = Vec::new();
    assert_eq!(merge_streams([empty.into_iter()]).count(), 0);
}
