//! Pieces into closed loops: duplicate edges removed, overlapping lines
//! merged, ends chained within the tolerance.

use super::*;
use rfa_shared::part::LoopArc;

/// Removes edges drawn twice and merges overlapping collinear lines.
pub(super) fn remove_duplicates(pieces: &mut Vec<Piece>, tol: f64, report: &mut DxfReport) {
    let q = |v: f64| (v / tol.max(1e-9)).round() as i64;
    // Arcs and curves: the same end points (either way), centre and radius.
    let mut seen: HashMap<(i64, i64, i64, i64, i64, i64, i64, usize), usize> = HashMap::new();
    let mut keep = vec![true; pieces.len()];
    for (i, p) in pieces.iter().enumerate() {
        if p.pts.len() == 2 && p.arc.is_none() {
            continue;
        }
        let (a, b) = (p.pts[0], *p.pts.last().unwrap());
        let (a, b) = if (a.x, a.y) <= (b.x, b.y) { (a, b) } else { (b, a) };
        let (c, r) = p.arc.unwrap_or((Point2::origin(), 0.0));
        // The middle of the curve tells the two arcs between the same ends apart.
        let mid = Point2::from((p.pts[(p.pts.len() - 1) / 2].coords + p.pts[p.pts.len() / 2].coords) / 2.0);
        let mid = if r > 0.0 { c + (mid - c).normalize() * r } else { mid };
        let key =
            (q(a.x), q(a.y), q(b.x), q(b.y), q(mid.x), q(mid.y), q(r), if p.arc.is_some() { 0 } else { p.pts.len() });
        if let Some(&first) = seen.get(&key) {
            keep[i] = false;
            report.duplicates_removed += 1;
            report.warnings.push(format!(
                "duplicate edge removed: {} repeats {} from ({:.4}, {:.4}) to ({:.4}, {:.4}) mm",
                p.origin, pieces[first].origin, a.x, a.y, b.x, b.y
            ));
        } else {
            seen.insert(key, i);
        }
    }
    // Lines: bucket by direction and offset, merge overlapping intervals.
    let mut buckets: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in pieces.iter().enumerate() {
        if p.pts.len() == 2 && p.arc.is_none() {
            let d = p.pts[1] - p.pts[0];
            let mut ang = d.y.atan2(d.x);
            if ang < 0.0 {
                ang += std::f64::consts::PI;
            }
            if ang >= std::f64::consts::PI - 1e-12 {
                ang = 0.0;
            }
            let n = Vector2::new(-ang.sin(), ang.cos());
            buckets.entry(((ang * 1e7).round() as i64, q(n.dot(&p.pts[0].coords)))).or_default().push(i);
        }
    }
    let mut added = Vec::new();
    for ((_, _), idx) in buckets {
        if idx.len() < 2 {
            continue;
        }
        let d = (pieces[idx[0]].pts[1] - pieces[idx[0]].pts[0]).normalize();
        let d = if d.x < -1e-12 || (d.x.abs() <= 1e-12 && d.y < 0.0) { -d } else { d };
        let mut iv: Vec<(f64, f64, usize)> = idx
            .iter()
            .map(|&i| {
                let (s0, s1) = (d.dot(&pieces[i].pts[0].coords), d.dot(&pieces[i].pts[1].coords));
                (s0.min(s1), s0.max(s1), i)
            })
            .collect();
        iv.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut k = 0;
        while k < iv.len() {
            let (mut lo, mut hi, first) = iv[k];
            let mut group = vec![first];
            while k + 1 < iv.len() && iv[k + 1].0 < hi - tol {
                k += 1;
                hi = hi.max(iv[k].1);
                lo = lo.min(iv[k].0);
                group.push(iv[k].2);
            }
            k += 1;
            if group.len() > 1 {
                let p0 = pieces[first].pts[0];
                let off = p0.coords - d * d.dot(&p0.coords);
                let (a, b) = (Point2::from(off + d * lo), Point2::from(off + d * hi));
                let exact_dup = group.iter().all(|&g| {
                    let (s0, s1) = (d.dot(&pieces[g].pts[0].coords), d.dot(&pieces[g].pts[1].coords));
                    (s0.min(s1) - lo).abs() <= tol && (s0.max(s1) - hi).abs() <= tol
                });
                if exact_dup {
                    report.duplicates_removed += group.len() - 1;
                    for &g in &group[1..] {
                        keep[g] = false;
                    }
                } else {
                    report.overlaps_merged += group.len() - 1;
                    for &g in &group {
                        keep[g] = false;
                    }
                    // Keep the merged line's ends exactly where a drawn end was.
                    let end_at = |s: f64| {
                        group
                            .iter()
                            .flat_map(|&g| pieces[g].pts.iter().copied())
                            .min_by(|x, y| (d.dot(&x.coords) - s).abs().total_cmp(&(d.dot(&y.coords) - s).abs()))
                            .unwrap()
                    };
                    added.push(Piece {
                        pts: vec![end_at(lo), end_at(hi)],
                        arc: None,
                        circle: false,
                        origin: pieces[first].origin.clone(),
                        layer: pieces[first].layer.clone(),
                    });
                }
                report.warnings.push(format!(
                    "{} overlapping lines from ({:.4}, {:.4}) to ({:.4}, {:.4}) mm {} ({} and others)",
                    group.len(),
                    a.x,
                    a.y,
                    b.x,
                    b.y,
                    if exact_dup { "were duplicates; one kept" } else { "merged into one" },
                    pieces[first].origin
                ));
            }
        }
    }
    let mut i = 0;
    pieces.retain(|_| {
        i += 1;
        keep[i - 1]
    });
    pieces.extend(added);
}

/// Chains pieces into closed loops (see the module doc).
pub(super) fn chain(pieces: Vec<Piece>, tol: f64) -> Result<Vec<ImportedLoop>, String> {
    // An entity that breaks the chain is often not a cut edge at all (a
    // bend, etch or centre line): say which ignore_layers entry leaves it out.
    let hint = |layers: &[&str]| -> String {
        if layers.is_empty() {
            return String::new();
        }
        let list = quoted(layers.iter().copied());
        format!("; if layer {list} holds no cut edges (bend, etch or centre lines), add ignore_layers = [{list}] to the descriptor")
    };
    // A line across the part ends on the middle of another edge.
    let touches_an_edge = |p: &Point2<f64>, not: usize| -> Option<usize> {
        pieces.iter().enumerate().position(|(i, q)| {
            i != not
                && q.pts.windows(2).any(|w| {
                    let (a, b) = (w[0], w[1]);
                    rfa_shared::part::point_segment_distance(p, &a, &b) <= tol
                        && (p - a).norm() > tol
                        && (p - b).norm() > tol
                })
        })
    };
    let cell = tol.max(1e-9) * 2.0;
    let key = |p: &Point2<f64>| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<(usize, bool)>> = HashMap::new();
    for (i, p) in pieces.iter().enumerate() {
        grid.entry(key(&p.pts[0])).or_default().push((i, false));
        grid.entry(key(p.pts.last().unwrap())).or_default().push((i, true));
    }
    let mut used = vec![false; pieces.len()];
    let near = |p: &Point2<f64>, used: &[bool]| -> Vec<(usize, bool)> {
        let (kx, ky) = key(p);
        let mut out = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &(i, at_end) in grid.get(&(kx + dx, ky + dy)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    let q = if at_end { *pieces[i].pts.last().unwrap() } else { pieces[i].pts[0] };
                    if !used[i] && (q - p).norm() <= tol {
                        out.push((i, at_end));
                    }
                }
            }
        }
        out
    };
    let mut loops = Vec::new();
    for seed in 0..pieces.len() {
        if used[seed] {
            continue;
        }
        used[seed] = true;
        let mut pts = pieces[seed].pts.clone();
        let mut arcs = Vec::new();
        let mut origins = vec![pieces[seed].origin.clone()];
        let mut layers: Vec<String> = pieces[seed].layer.iter().map(|l| l.to_string()).collect();
        let mut last = seed;
        if let Some((c, r)) = pieces[seed].arc {
            arcs.push(LoopArc { first_vertex: 0, edge_count: pts.len() - 1, centre_mm: c, radius_mm: r });
        }
        loop {
            let (start, end) = (pts[0], *pts.last().unwrap());
            let others = near(&end, &used);
            let closes = pts.len() > 2 && (end - start).norm() <= tol;
            match (closes, others.as_slice()) {
                (true, []) => {
                    pts.pop();
                    let n = pts.len();
                    for a in &mut arcs {
                        a.first_vertex %= n;
                    }
                    // Chained ends are shared with the neighbouring piece,
                    // whose end may lie up to the chain tolerance away (CAD
                    // files round their coordinates): put an arc's vertices
                    // back on its circle, so that it stays exact.
                    for a in &arcs {
                        for k in 0..=a.edge_count {
                            let v = &mut pts[(a.first_vertex + k) % n];
                            let w = *v - a.centre_mm;
                            let off = (w.norm() - a.radius_mm).abs();
                            if off > 0.0 && off <= tol && w.norm() > 0.0 {
                                *v = a.centre_mm + w * (a.radius_mm / w.norm());
                            }
                        }
                    }
                    let origin = if origins.len() <= 3 {
                        origins.iter().map(|o| o.to_string()).collect::<Vec<_>>().join(", ")
                    } else {
                        format!("{}, {} and {} more", origins[0], origins[1], origins.len() - 2)
                    };
                    loops.push(ImportedLoop {
                        vertices_mm: pts,
                        arcs,
                        from_circle: origins.len() == 1 && pieces[seed].circle,
                        origin,
                        layers: std::mem::take(&mut layers),
                    });
                    break;
                }
                (false, []) => {
                    let nearest = pieces
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| !used[*i])
                        .flat_map(|(_, p)| [p.pts[0], *p.pts.last().unwrap()])
                        .chain([start])
                        .map(|q| (q - end).norm())
                        .filter(|d| *d > tol)
                        .fold(f64::INFINITY, f64::min);
                    return Err(format!(
                        "open contour: the end of {} at ({:.4}, {:.4}) mm meets no other end (the nearest end is {:.4} mm away, chain_tolerance_mm = {tol}); close the drawing there, or raise chain_tolerance_mm above the gap{}",
                        origins.last().unwrap(),
                        end.x,
                        end.y,
                        nearest,
                        match (touches_an_edge(&end, last), pieces[last].layer.as_deref()) {
                            (Some(j), Some(layer)) if pieces[j].layer.as_deref() != Some(layer) => format!(
                                "; it ends on the middle of {}, as a line across the part does{}",
                                pieces[j].origin,
                                hint(&[layer])
                            ),
                            _ => String::new(),
                        }
                    ));
                }
                (false, [(i, reversed)]) => {
                    let (i, reversed) = (*i, *reversed);
                    used[i] = true;
                    last = i;
                    let mut next = pieces[i].pts.clone();
                    if reversed {
                        next.reverse();
                    }
                    if let Some((c, r)) = pieces[i].arc {
                        arcs.push(LoopArc {
                            first_vertex: pts.len() - 1,
                            edge_count: next.len() - 1,
                            centre_mm: c,
                            radius_mm: r,
                        });
                    }
                    pts.extend(next.into_iter().skip(1));
                    origins.push(pieces[i].origin.clone());
                    if let Some(l) = &pieces[i].layer {
                        if !layers.iter().any(|x| x.as_str() == &**l) {
                            layers.push(l.to_string());
                        }
                    }
                }
                _ => {
                    let names: Vec<String> = others.iter().map(|(i, _)| pieces[*i].origin.to_string()).collect();
                    // The one layer with a single end here, beside a layer
                    // with two (the contour it would branch off), is suspect.
                    let mut count: Vec<(&str, usize)> = Vec::new();
                    for i in others.iter().map(|(i, _)| *i).chain([last]) {
                        if let Some(l) = pieces[i].layer.as_deref() {
                            match count.iter_mut().find(|c| c.0 == l) {
                                Some(c) => c.1 += 1,
                                None => count.push((l, 1)),
                            }
                        }
                    }
                    let single: Vec<&str> = count.iter().filter(|c| c.1 == 1).map(|c| c.0).collect();
                    let layers: Vec<&str> =
                        if single.len() == 1 && count.iter().any(|c| c.1 >= 2) { single } else { Vec::new() };
                    return Err(format!(
                        "three or more ends meet at ({:.4}, {:.4}) mm ({} and {}); the outline is ambiguous: remove the extra or crossing entity{}",
                        end.x,
                        end.y,
                        origins.last().unwrap(),
                        names.join(", "),
                        hint(&layers)
                    ));
                }
            }
        }
    }
    Ok(loops)
}
