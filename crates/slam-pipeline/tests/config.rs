//! The configuration: the documented example parses, defaults are the documented ones, unknown
//! keys and bad values are errors naming the key.

use slam_pipeline::{LoopKernel, PipelineConfig, Variant};

#[test]
fn the_documented_example_parses_to_the_defaults() {
    let example = r#"
variant = "lloa-pgo"

[motion]
use_wheel_odometry = true
max_odometry_gap_s = 1.0
max_odometry_wait_s = 0.5

[graph]
odometry_sigmas = [0.02, 0.02, 0.01]
odometry_information_scale = 1.0
odometry_sigma_floor = [0.01, 0.01, 0.005]
loop_sigma_floor = [0.05, 0.05, 0.02]
loop_kernel = "huber"
loop_kernel_width = 1.0
prior_sigma = 0.001

[occupancy]
resolution_m = 0.05
"#;
    let c: PipelineConfig = toml::from_str(example).expect("parses");
    assert_eq!(c, PipelineConfig::default());
    c.validate().expect("valid");
    let empty: PipelineConfig = toml::from_str("").expect("parses");
    assert_eq!(empty, PipelineConfig::default());
}

#[test]
fn every_variant_round_trips_by_name() {
    for v in Variant::ALL {
        let c: PipelineConfig =
            toml::from_str(&format!("variant = \"{}\"", v.name())).expect("parses");
        assert_eq!(c.variant, v);
    }
    assert!(!Variant::Lloa.switches().pgo && Variant::LloaPgo.switches().pgo);
    assert!(Variant::LloaImupiPgoCbmember.switches().cbmember);
}

#[test]
fn unknown_keys_and_bad_values_are_errors() {
    assert!(toml::from_str::<PipelineConfig>("varaint = \"lloa\"").is_err());
    assert!(toml::from_str::<PipelineConfig>("[graph]\nloop_kernal = \"dcs\"").is_err());
    assert!(toml::from_str::<PipelineConfig>("variant = \"lloa-fast\"").is_err());
    let c: PipelineConfig = toml::from_str("[graph]\nprior_sigma = -1.0").expect("parses");
    let e = c.validate().expect_err("negative sigma");
    assert!(e.to_string().contains("graph.prior_sigma"), "{e}");
    let c: PipelineConfig = toml::from_str("[occupancy]\nresolution_m = 0.0").expect("parses");
    assert!(c.validate().expect_err("zero").to_string().contains("occupancy.resolution_m"));
    let c: PipelineConfig =
        toml::from_str("[graph]\nloop_kernel = \"dcs\"\nloop_kernel_width = 2.0").expect("ok");
    assert_eq!(c.graph.loop_kernel, LoopKernel::Dcs);
    c.loop_kernel().expect("valid kernel");
}
