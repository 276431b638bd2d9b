//! Live marker input over loopback: a streamed take arrives frame by frame, in order, as sent;
//! late, repeated, skipped and malformed datagrams are counted, never fatal; a sender that
//! numbers from 0 again is followed.

use markerskin::live::{send_take, LivePacket, LiveSource};
use std::net::UdpSocket;
use std::time::Duration;

fn cheeks() -> markerskin::mocap::Take {
    markerskin::defaults::take("CheeksMoCap.trc").unwrap()
}

/// Frame `k` arrived as frame `first + k` of `take` (f32 on the wire, NaN kept).
fn assert_frame(take: &markerskin::mocap::Take, f: &markerskin::live::LiveFrame, at: usize) {
    for m in 0..take.markers() {
        let want = take.position(at, m);
        let got = f.positions[m].to_array();
        for c in 0..3 {
            let ok = (want[c].is_nan() && got[c].is_nan()) || (want[c] as f32) as f64 == got[c];
            assert!(ok, "frame {at} marker {m}: {want:?} sent, {got:?} received");
        }
    }
    assert_eq!(f.unknown, 0);
}

#[test]
fn a_streamed_take_arrives_in_order_and_bad_datagrams_are_counted() {
    let take = cheeks();
    let mut source = LiveSource::bind("udp://127.0.0.1:0", take.labels.clone()).unwrap();
    let to = source.local_addr().unwrap();
    let url = format!("udp://{to}");
    let sender = {
        let (take, url) = (take.clone(), url.clone());
        std::thread::spawn(move || {
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            s.send_to(b"MSK1 is not a frame", to).unwrap();
            send_take(&take, &url, 100..220, Some(600.0)).unwrap()
        })
    };
    let mut got = Vec::new();
    while got.len() < 120 {
        match source.next_frame(Duration::from_secs(10)).unwrap() {
            Some(f) => got.push(f),
            None => break,
        }
    }
    assert_eq!(sender.join().unwrap(), 120);
    assert_eq!(got.len(), 120, "every frame sent arrived");
    for (k, f) in got.iter().enumerate() {
        assert_eq!(f.frame, k as u32);
        assert!((f.time_s - (100 + k) as f64 / take.rate_hz).abs() < 1e-9);
        assert_frame(&take, f, 100 + k);
    }
    let stats = source.stats();
    assert_eq!(
        (stats.delivered, stats.malformed, stats.late, stats.dropped),
        (120, 1, 0, 0)
    );

    // A repeated frame and a reordered one come late; a jump counts the frames skipped, less
    // the one that came after all.
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    let packet = |frame: u32| {
        LivePacket {
            frame,
            time_s: 0.0,
            markers: vec![
                ("Chin".into(), [0.1, f32::NAN, 0.3]),
                ("Nobody".into(), [0.0; 3]),
            ],
        }
        .encode()
        .unwrap()
    };
    for frame in [119, 125, 124] {
        s.send_to(&packet(frame), to).unwrap();
    }
    let f = source.next_frame(Duration::from_secs(10)).unwrap().unwrap();
    assert_eq!(f.frame, 125);
    assert_eq!(f.unknown, 1, "a label the source does not expect");
    let chin = take.marker_index("Chin").unwrap();
    assert!(f.positions[chin].y.is_nan() && f.positions[chin].x == 0.1f32 as f64);
    assert!(
        f.positions[(chin + 1) % take.markers()].is_nan(),
        "a marker not sent is missing"
    );
    assert!(source
        .next_frame(Duration::from_millis(300))
        .unwrap()
        .is_none());
    let stats = source.stats();
    assert_eq!(
        (stats.delivered, stats.late, stats.reordered, stats.dropped),
        (121, 2, 1, 4)
    );
    // Again, now repeated: late, not reordered twice.
    s.send_to(&packet(124), to).unwrap();
    assert!(source
        .next_frame(Duration::from_millis(300))
        .unwrap()
        .is_none());
    let stats = source.stats();
    assert_eq!((stats.late, stats.reordered, stats.dropped), (3, 1, 4));

    // The sender numbers from 0 again (a second replay, a restarted bridge): a new stream,
    // followed from its first frame instead of waiting out the old numbers as late.
    assert_eq!(send_take(&take, &url, 0..3, Some(0.0)).unwrap(), 3);
    for k in 0..3 {
        let f = source.next_frame(Duration::from_secs(10)).unwrap().unwrap();
        assert_eq!(f.frame, k);
        assert_frame(&take, &f, k as usize);
    }
    let stats = source.stats();
    assert_eq!(
        (stats.delivered, stats.late, stats.dropped, stats.restarts),
        (124, 3, 4, 1)
    );
}

/// A stale or duplicated datagram does not restart the stream (the frame after a restart's
/// first confirms it), numbers count on past u32's end, and what a frame carries that the
/// source cannot use (duplicate labels, unknown ones, far-off samples) is counted.
#[test]
fn restarts_are_confirmed_numbers_wrap_and_unusable_samples_are_counted() {
    let mut source =
        LiveSource::bind("udp://127.0.0.1:0", vec!["Chin".into(), "Nose".into()]).unwrap();
    let to = source.local_addr().unwrap();
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    let packet = |frame: u32, markers: Vec<(String, [f32; 3])>| {
        LivePacket {
            frame,
            time_s: 0.0,
            markers,
        }
        .encode()
        .unwrap()
    };
    let plain = |frame: u32| packet(frame, vec![("Chin".into(), [0.1, 0.2, 0.3])]);
    // Sends `sent` and returns the frame numbers handed over.
    let frames = |source: &mut LiveSource, sent: &[u32]| -> Vec<u32> {
        for &f in sent {
            s.send_to(&plain(f), to).unwrap();
        }
        let mut got = Vec::new();
        while let Some(f) = source.next_frame(Duration::from_millis(300)).unwrap() {
            got.push(f.frame);
        }
        got
    };
    // Past u32's end, with one stale datagram from before it.
    let before: Vec<u32> = (u32::MAX - 15..=u32::MAX).collect();
    assert_eq!(frames(&mut source, &before), before);
    assert_eq!(
        frames(&mut source, &[0, 1, 2, u32::MAX - 1, 3]),
        vec![0, 1, 2, 3]
    );
    let st = source.stats();
    assert_eq!((st.late, st.dropped, st.restarts), (1, 0, 0));
    // A duplicate of frame 0 long after it: late, not a new stream.
    let on: Vec<u32> = (4..40).collect();
    assert_eq!(frames(&mut source, &on), on);
    assert_eq!(frames(&mut source, &[0, 40]), vec![40]);
    let st = source.stats();
    assert_eq!((st.late, st.dropped, st.restarts), (2, 0, 0));
    // A sender numbering from 0 again: followed from its first frame once the next comes.
    assert_eq!(frames(&mut source, &[0, 1, 2]), vec![0, 1, 2]);
    let st = source.stats();
    assert_eq!((st.late, st.dropped, st.restarts), (2, 0, 1));
    // Two markers of one label: malformed. An unknown label and a far-off sample: counted,
    // the sample read as unseen.
    s.send_to(
        &packet(
            3,
            vec![("Chin".into(), [0.0; 3]), ("Chin".into(), [1.0; 3])],
        ),
        to,
    )
    .unwrap();
    s.send_to(
        &packet(
            4,
            vec![
                ("Chin".into(), [1e30, 0.0, 0.0]),
                ("Nobody".into(), [0.0; 3]),
            ],
        ),
        to,
    )
    .unwrap();
    let f = source.next_frame(Duration::from_secs(5)).unwrap().unwrap();
    assert_eq!((f.frame, f.unknown), (4, 1));
    assert!(f.positions[0].is_nan());
    let st = source.stats();
    assert_eq!((st.malformed, st.unknown, st.implausible), (1, 1, 1));
}

#[test]
fn every_truncated_or_padded_frame_is_refused_by_offset_not_by_a_panic() {
    let take = cheeks();
    let bytes = LivePacket {
        frame: 7,
        time_s: 1.5,
        markers: take
            .labels
            .iter()
            .enumerate()
            .map(|(m, l)| (l.clone(), take.position(3, m).map(|c| c as f32)))
            .collect(),
    }
    .encode()
    .unwrap();
    let back = LivePacket::decode(&bytes).unwrap();
    assert_eq!(
        (back.frame, back.time_s, back.markers.len()),
        (7, 1.5, take.markers())
    );
    for n in 0..bytes.len() {
        let err = LivePacket::decode(&bytes[..n]).unwrap_err().to_string();
        assert!(err.starts_with("live packet:"), "{err}");
    }
    let mut padded = bytes.clone();
    padded.push(0);
    assert!(LivePacket::decode(&padded).is_err());
}

#[test]
fn the_stream_command_replays_a_take_to_a_live_source() {
    let take = cheeks();
    let mut source = LiveSource::bind("udp://127.0.0.1:0", take.labels.clone()).unwrap();
    let to = format!("udp://{}", source.local_addr().unwrap());
    let path = markerskin::defaults::asset("assets/takes/CheeksMoCap.trc");
    let out = crate::command::markerskin()
        .args(["stream", path.to_str().unwrap(), "--to", &to])
        .args(["--rate", "0", "--first", "10", "--frames", "40"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("sent 40 frames"));
    for k in 0..40 {
        let f = source.next_frame(Duration::from_secs(10)).unwrap().unwrap();
        assert_eq!(f.frame, k);
        assert_frame(&take, &f, 10 + k as usize);
    }
    let bad = crate::command::markerskin()
        .args([
            "stream",
            path.to_str().unwrap(),
            "--to",
            "tcp://127.0.0.1:1",
        ])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("udp://HOST:PORT"));
    // A rate too slow to wait for (or past a duration's range), and benches too large to hold
    // in memory: refused by name, not a panic or an abort.
    let refused = |args: &[&str], says: &str| {
        let o = crate::command::markerskin().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    };
    let p = path.to_str().unwrap();
    refused(&["stream", p, "--to", &to, "--rate", "1e-300"], "rate");
    refused(&["bench", "--cpu", "--frames", "1000000"], "--frames");
    refused(&["bench", "--cpu", "--vertices", "60000000"], "--vertices");
    refused(
        &[
            "bench",
            "--cpu",
            "--vertices",
            "10000000",
            "--frames",
            "100000",
        ],
        "16 GiB",
    );
}

/// CheeksMoCap with the set's rigid markers, its first complete frame, and frame `f` of it as
/// a live frame would carry it (per label, NaN where missing).
struct Steadied {
    take: markerskin::mocap::Take,
    set: markerskin::markerset::MarkerSet,
    rigid: Vec<usize>,
    first: usize,
}

impl Steadied {
    fn cheeks() -> Steadied {
        let take = cheeks();
        let set = markerskin::markerset::MarkerSet::resolve("animface41").unwrap();
        let rigid = markerskin::clean::rigid_indices(&take, &set).unwrap();
        let mut s = Steadied {
            take,
            set,
            rigid,
            first: 0,
        };
        s.first = (0..s.take.frames())
            .find(|&f| s.at(f).iter().all(|p| p.is_finite()))
            .unwrap();
        s
    }

    fn at(&self, f: usize) -> Vec<glam::DVec3> {
        (0..self.take.markers())
            .map(|m| glam::DVec3::from(self.take.position(f, m)))
            .collect()
    }
}

#[test]
fn a_live_take_is_steadied_frame_by_frame_as_the_whole_take_is() {
    use glam::DVec3;
    use markerskin::clean::rigid::estimate_head_motion;
    use markerskin::live::LiveSteadier;
    let c = Steadied::cheeks();
    let (take, set, rigid, first) = (&c.take, &c.set, &c.rigid, c.first);
    let at = |f: usize| c.at(f);
    let track = estimate_head_motion(take, rigid, first).unwrap();
    let mut steady = LiveSteadier::new(&take.labels, set, None).unwrap();
    let hidden = take.marker_index("Mouth_Lend").unwrap();
    let (mut worst_head, mut worst_fill, mut fills) = (0.0f64, 0.0f64, 0);
    // The fill against holding the last position seen, summed.
    let (mut fill_sum, mut hold_sum, mut last_seen) = (0.0f64, 0.0f64, DVec3::NAN);
    for f in 0..take.frames() {
        let mut seen = at(f);
        let truth = seen[hidden];
        let hide = f > first + 10 && f % 3 == 0;
        if hide {
            seen[hidden] = DVec3::NAN;
        }
        let Some(out) = steady.frame(&seen).unwrap() else {
            assert!(f < first, "frame {f}: the rest pose is frame {first}");
            continue;
        };
        let Some(t) = track.frames[f] else { continue };
        for &r in rigid {
            let p = steady.rest().unwrap()[r];
            worst_head = worst_head.max((out.head.apply(p) - t.apply(p)).length());
        }
        let steadied = t.inverse().apply(truth);
        if hide && truth.is_finite() && last_seen.is_finite() {
            fills += 1;
            let e = (out.markers[hidden] - steadied).length();
            worst_fill = worst_fill.max(e);
            fill_sum += e;
            hold_sum += (last_seen - steadied).length();
        }
        if !hide && truth.is_finite() {
            last_seen = steadied;
        }
        assert!(out.markers.iter().all(|p| p.is_finite()), "frame {f}");
    }
    let n = fills.max(1) as f64;
    eprintln!(
        "head pose within {worst_head:.2e} m of the whole take's; {fills} fills of Mouth_Lend: \
         mean {:.2} mm, worst {:.2} mm (holding the last seen: mean {:.2} mm)",
        fill_sum / n * 1e3,
        worst_fill * 1e3,
        hold_sum / n * 1e3
    );
    assert!(worst_head < 1e-6, "{worst_head}");
    assert!(
        fills > 100 && worst_fill < 2e-3,
        "{fills} fills, worst {worst_fill} m"
    );
    assert!(
        fill_sum < 0.8 * hold_sum,
        "the neighbours' motion beats holding still"
    );
    assert!(steady.frame(&at(0)[1..]).is_err());
}

/// With the weights the chain learnt from a take, the live head pose of that take's frames is
/// the chain's, frame by frame.
#[test]
fn a_live_take_weighted_by_rigidity_is_fitted_as_the_chain_fits_it() {
    use markerskin::clean::rigidity::estimate_head_motion_by_rigidity;
    use markerskin::live::LiveSteadier;
    let c = Steadied::cheeks();
    let (take, set, rigid, first) = (&c.take, &c.set, &c.rigid, c.first);
    let at = |f: usize| c.at(f);
    let (track, rigidity) = estimate_head_motion_by_rigidity(take, rigid, first).unwrap();
    let mut steady = LiveSteadier::new(&take.labels, set, None)
        .unwrap()
        .weighted(&rigidity)
        .unwrap();
    let mut plain = LiveSteadier::new(&take.labels, set, None).unwrap();
    let (mut worst, mut apart) = (0.0f64, 0.0f64);
    for f in first..take.frames() {
        let (Some(out), Some(base)) = (steady.frame(&at(f)).unwrap(), plain.frame(&at(f)).unwrap())
        else {
            continue;
        };
        let Some(t) = track.frames[f] else { continue };
        for &r in rigid {
            let p = steady.rest().unwrap()[r];
            worst = worst.max((out.head.apply(p) - t.apply(p)).length());
            apart = apart.max((out.head.apply(p) - base.head.apply(p)).length());
        }
    }
    eprintln!(
        "{rigidity:?}: within {worst:.2e} m of the chain's, {apart:.2e} m from the plain fit"
    );
    assert!(worst < 1e-6, "{worst}");
    // The weights are not all 1 on this take, so the check can tell the two fits apart.
    assert!(apart > 1e-5, "{apart}");
    // Weights that are not one per label, or not positive, are refused by field.
    let fresh = || LiveSteadier::new(&take.labels, set, None).unwrap();
    let mut short = rigidity.clone();
    short.weights.pop();
    let err = fresh().weighted(&short).err().unwrap();
    assert_eq!(err.field(), Some("rigidity.weights"), "{err}");
    let mut zero = rigidity.clone();
    zero.weights[2] = 0.0;
    let err = fresh().weighted(&zero).err().unwrap();
    assert_eq!(err.field(), Some("rigidity.weights[2]"), "{err}");
}

#[test]
fn a_performer_in_another_volume_is_rebased_onto_the_reference_rest() {
    use glam::{DQuat, DVec3};
    use markerskin::clean::rigid::RigidTransform;
    use markerskin::live::LiveSteadier;
    let take = cheeks();
    let set = markerskin::markerset::MarkerSet::resolve("animface41").unwrap();
    let at = |f: usize| -> Vec<DVec3> {
        (0..take.markers())
            .map(|m| DVec3::from(take.position(f, m)))
            .collect()
    };
    // Another capture volume: the same performance turned 40° and moved 2 m.
    let volume = RigidTransform {
        rotation: DQuat::from_euler(glam::EulerRot::YXZ, 0.7, -0.2, 0.1),
        translation: DVec3::new(2.0, -0.5, 1.0),
    };
    let moved = |f: usize| {
        at(f)
            .into_iter()
            .map(|p| volume.apply(p))
            .collect::<Vec<_>>()
    };
    let reference = at(0);
    // With the take's own rest and volume, the rest is the reference itself.
    let mut same = LiveSteadier::new(&take.labels, &set, Some(reference.clone())).unwrap();
    let mut rebased = LiveSteadier::rebased(&take.labels, &set, reference.clone()).unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for f in (0..take.frames()).step_by(7) {
        let want = same.frame(&at(f)).unwrap().unwrap();
        let got = rebased.frame(&moved(f)).unwrap().unwrap();
        for (a, b) in want.markers.iter().zip(&got.markers) {
            worst.0 = worst.0.max((*a - *b).length());
        }
        for p in &reference {
            worst.1 = worst
                .1
                .max((want.head.apply(*p) - got.head.apply(*p)).length());
        }
    }
    assert!(worst.0 < 1e-9 && worst.1 < 1e-9, "{worst:?} m");
    // A performer whose first frame is not the reference's rest: that frame is their rest,
    // so it comes out as the reference, with no head motion.
    let off_reference = |markers: &[DVec3]| {
        markers
            .iter()
            .zip(&reference)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max)
    };
    let mut later = LiveSteadier::rebased(&take.labels, &set, reference.clone()).unwrap();
    let first = later.frame(&moved(600)).unwrap().unwrap();
    let off = off_reference(&first.markers);
    assert!(off < 1e-9 && first.head.angle() < 1e-9, "{off} m");
    // After it, the performer's motion from frame 600 (steadied against frame 600 in the
    // take's own volume), turned onto the reference by the fit of 600's rigid markers to it.
    let rigid = markerskin::clean::rigid_indices(&take, &set).unwrap();
    let (from, to): (Vec<DVec3>, Vec<DVec3>) =
        rigid.iter().map(|&i| (at(600)[i], reference[i])).unzip();
    let onto = markerskin::clean::rigid::kabsch(&from, &to).unwrap();
    let mut own = LiveSteadier::new(&take.labels, &set, Some(at(600))).unwrap();
    let want = own.frame(&at(700)).unwrap().unwrap();
    let got = later.frame(&moved(700)).unwrap().unwrap();
    let (mut off, mut motion) = (0.0f64, 0.0f64);
    for m in 0..take.markers() {
        let carried = reference[m] + onto.rotation * (want.markers[m] - at(600)[m]);
        off = off.max((got.markers[m] - carried).length());
        motion = motion.max((want.markers[m] - at(600)[m]).length());
    }
    assert!(
        off < 1e-9 && motion > 1e-3,
        "{off} m off, the motion {motion} m"
    );
    assert!(LiveSteadier::rebased(&take.labels, &set, reference[1..].to_vec()).is_err());
    // A complete frame whose markers all sit on one point (a bridge's placeholder) is no rest
    // pose: refused and counted, and the next complete frame becomes the rest.
    let mut wary = LiveSteadier::rebased(&take.labels, &set, reference.clone()).unwrap();
    let placeholder = vec![DVec3::new(0.1, 0.2, 0.3); take.markers()];
    assert!(wary.frame(&placeholder).unwrap().is_none());
    assert_eq!(wary.refused_rests(), 1);
    let first = wary.frame(&moved(600)).unwrap().unwrap();
    let off = off_reference(&first.markers);
    assert!(off < 1e-9 && wary.refused_rests() == 1, "{off} m");
    // A reference whose own rigid markers sit on one point is refused at once.
    let flat = vec![DVec3::new(0.1, 0.2, 0.3); take.markers()];
    assert!(LiveSteadier::rebased(&take.labels, &set, flat).is_err());
}
