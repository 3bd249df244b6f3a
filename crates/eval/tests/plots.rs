//! The pictures are decoded and inspected: each trajectory is drawn where its data says, in its
//! colour, error lines join associated poses, and nothing is drawn where there is no data.

use eval::plot::{
    BACKGROUND_RGB, ERROR_RGB, ESTIMATE_RGB, FigureOptions, OccupancyGrid, REFERENCE_RGB, RgbImage,
    decode_png, error_figure, occupancy_figure, trajectory_figure,
};

/// Whether `colour` is within `radius` pixels of `(x, y)`.
fn near(img: &RgbImage, (x, y): (i64, i64), colour: [u8; 3], radius: i64) -> bool {
    (-radius..=radius)
        .any(|dx| (-radius..=radius).any(|dy| img.pixel(x + dx, y + dy) == Some(colour)))
}

/// Whether a red (error-line) pixel, possibly anti-aliased against white or grey, is within
/// `radius` pixels of `(x, y)`.
fn near_red(img: &RgbImage, (x, y): (i64, i64), radius: i64) -> bool {
    (-radius..=radius).any(|dx| {
        (-radius..=radius).any(|dy| {
            img.pixel(x + dx, y + dy).is_some_and(|[r, g, b]| {
                r >= 200 && i32::from(r) - i32::from(g) > 40 && i32::from(r) - i32::from(b) > 40
            })
        })
    })
}

fn circle(r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            (r * a.cos(), r * a.sin())
        })
        .collect()
}

#[test]
fn trajectories_are_drawn_where_they_are() {
    let reference = circle(10.0, 72);
    let estimate = circle(14.0, 72);
    let fig = trajectory_figure(
        &reference,
        &estimate,
        true,
        &FigureOptions { title: "overlay".into(), width: 700, height: 700 },
    )
    .expect("renders");
    let img = decode_png(&fig.png).expect("decodes");
    assert_eq!((img.width, img.height), (700, 700));
    for (k, (r, e)) in reference.iter().zip(&estimate).enumerate() {
        assert!(
            near(&img, fig.map.to_pixel(r.0, r.1), REFERENCE_RGB, 2),
            "reference vertex {k} not drawn"
        );
        assert!(
            near(&img, fig.map.to_pixel(e.0, e.1), ESTIMATE_RGB, 2),
            "estimate vertex {k} not drawn"
        );
        let mid = ((r.0 + e.0) / 2.0, (r.1 + e.1) / 2.0);
        assert!(near_red(&img, fig.map.to_pixel(mid.0, mid.1), 1), "error line {k} not drawn");
    }
    // Equal scale on both axes: a circle stays a circle.
    let (x0, _) = fig.map.to_pixel(-14.0, 0.0);
    let (x1, _) = fig.map.to_pixel(14.0, 0.0);
    let (_, y0) = fig.map.to_pixel(0.0, -14.0);
    let (_, y1) = fig.map.to_pixel(0.0, 14.0);
    assert!(((x1 - x0) - (y0 - y1)).abs() <= 2, "{} vs {}", x1 - x0, y0 - y1);
    // Inside radius 16 (clear of the legend), estimate- and reference-coloured pixels lie on
    // their circles only; the centre is empty.
    let (mut n_est, mut n_ref) = (0, 0);
    for py in 0..img.height as i64 {
        for px in 0..img.width as i64 {
            let c = img.pixel(px, py).unwrap();
            let fx = fig.map.x_range.0
                + (px as f64 - fig.map.px_x.0) / (fig.map.px_x.1 - fig.map.px_x.0)
                    * (fig.map.x_range.1 - fig.map.x_range.0);
            let fy = fig.map.y_range.0
                + (py as f64 - fig.map.px_y.0) / (fig.map.px_y.1 - fig.map.px_y.0)
                    * (fig.map.y_range.1 - fig.map.y_range.0);
            let rad = fx.hypot(fy);
            if rad > 16.0 {
                continue;
            }
            if c == ESTIMATE_RGB {
                n_est += 1;
                assert!((rad - 14.0).abs() < 0.5, "estimate colour at radius {rad}");
            }
            if c == REFERENCE_RGB {
                n_ref += 1;
                assert!((rad - 10.0).abs() < 0.5, "reference colour at radius {rad}");
            }
        }
    }
    assert!(n_est > 500 && n_ref > 300, "{n_est} {n_ref}");
    let centre =
        img.pixel(fig.map.to_pixel(0.0, 0.0).0 + 3, fig.map.to_pixel(0.0, 0.0).1 + 3).unwrap();
    assert!(centre != ESTIMATE_RGB && centre != REFERENCE_RGB && centre != ERROR_RGB);
    assert!(fig.svg.starts_with("<svg") && fig.svg.contains("overlay"));
    assert!(
        fig.svg.to_ascii_uppercase().contains("#1F77B4") || fig.svg.contains("rgb(31,119,180)")
    );
}

#[test]
fn error_over_time_is_drawn_where_it_is() {
    let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.5).collect();
    let e: Vec<f64> = t.iter().map(|t| 1.0 + (t * 0.3).sin()).collect();
    let fig = error_figure(&t, &e, "APE (m)", &FigureOptions::default()).unwrap();
    let img = decode_png(&fig.png).unwrap();
    for (ti, ei) in t.iter().zip(&e) {
        assert!(
            near(&img, fig.map.to_pixel(*ti, *ei), ERROR_RGB, 2),
            "error at t = {ti} not drawn"
        );
    }
    // Well below the curve's minimum (0) nothing red.
    let below = fig.map.to_pixel(10.0, -0.05);
    assert!(!near(&img, below, ERROR_RGB, 1) || fig.map.y_range.0 > -0.05);
    assert!(error_figure(&t, &e[..3], "x", &FigureOptions::default()).is_err());
    assert!(error_figure(&[0.0], &[f64::NAN], "x", &FigureOptions::default()).is_err());
}

#[test]
fn occupancy_cells_and_trajectory_are_where_they_are() {
    let (w, h) = (40, 20);
    let mut cells = vec![0.0; w * h];
    for row in 0..h {
        for col in 0..w {
            if col < 5 {
                cells[row * w + col] = f64::NAN; // unknown strip on the west
            }
            if row == 15 && col >= 10 {
                cells[row * w + col] = 1.0; // a wall, north
            }
        }
    }
    let grid =
        OccupancyGrid { width: w, height: h, resolution_m: 0.5, origin_m: (-5.0, 2.0), cells };
    let path = vec![(0.0, 4.0), (10.0, 4.0)];
    let fig = occupancy_figure(&grid, &path, 4).unwrap();
    let img = decode_png(&fig.png).unwrap();
    assert_eq!((img.width, img.height), (160, 80));
    // Cell (col 20, row 15) centre in world: x = -5 + 20.5·0.5, y = 2 + 15.5·0.5.
    let wall = fig.map.to_pixel(-5.0 + 20.5 * 0.5, 2.0 + 15.5 * 0.5);
    assert_eq!(img.pixel(wall.0, wall.1), Some([0, 0, 0]));
    let free = fig.map.to_pixel(-5.0 + 20.5 * 0.5, 2.0 + 10.5 * 0.5);
    assert_eq!(img.pixel(free.0, free.1), Some(BACKGROUND_RGB));
    let unknown = fig.map.to_pixel(-5.0 + 2.5 * 0.5, 2.0 + 10.5 * 0.5);
    assert_eq!(img.pixel(unknown.0, unknown.1), Some([205, 205, 205]));
    assert!(near(&img, fig.map.to_pixel(5.0, 4.0), ESTIMATE_RGB, 1));
    assert!(fig.svg.contains("data:image/png;base64,") && fig.svg.contains("polyline"));
    let bad = OccupancyGrid { cells: vec![0.0; 3], ..grid };
    assert!(occupancy_figure(&bad, &[], 1).is_err());
}
