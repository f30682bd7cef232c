//! Tests of `beliefsteer::risk::rollout`.

use beliefsteer::risk::rollout::*;
use beliefsteer::risk::{RequestKey, RiskStream};
use beliefsteer::rng::key_from_seed;
use std::sync::Arc;

fn key(request: u32) -> RequestKey {
    RequestKey {
        seed: 0x1234_5678_9abc,
        trial: 3,
        step: 17,
        request,
    }
}

fn bits<const N: usize>(x: [f64; N]) -> [u64; N] {
    x.map(f64::to_bits)
}

#[test]
fn partial_normals_are_the_full_ones() {
    let rk = key(4);
    let seed = key_from_seed(rk.seed);
    for stream in [RiskStream::Rollout, RiskStream::Entropy] {
        for sample in [0, 1, 99, 1000] {
            for t in [0, 1, 29, 200] {
                let z = normals(seed, &rk, stream, sample, t, 0);
                let z3 = normals3(seed, &rk, stream, sample, t, 0);
                let z2 = normals2(seed, &rk, stream, sample, t, 0);
                assert_eq!(bits(z3), bits([z[0], z[1], z[2]]));
                assert_eq!(bits(z2), bits([z[0], z[1]]));
            }
        }
    }
}

/// A sample's draws are its blocks' normals; the table and the streamed draws, sample by
/// sample and in groups, are bit for bit those.
#[test]
fn tabled_and_streamed_draws_are_the_blocks_normals() {
    for (samples, steps) in [(1, 1), (7, 0), (10, 30), (37, 5)] {
        let rk = key(samples as u32);
        let seed = key_from_seed(rk.seed);
        let table = NoiseTable::build(rk, samples, steps);
        let tabled = RolloutNoise::Table(Arc::new(NoiseTable::build(rk, samples, steps)));
        let streamed = RolloutNoise::Stream {
            key: seed,
            rk,
            steps,
        };
        for k in 0..samples {
            let mut z = vec![[0.0; 3]; steps];
            let tz = draw_sample(seed, &rk, k, &mut z);
            assert_eq!(
                tz.to_bits(),
                normals(seed, &rk, RiskStream::Rollout, k, 0, 0)[3].to_bits()
            );
            for (t, zt) in z.iter().enumerate() {
                let full = normals(seed, &rk, RiskStream::Rollout, k, t, 0);
                assert_eq!(bits(*zt), bits([full[0], full[1], full[2]]));
            }
            let (ttz, tzs) = table.sample(k);
            assert_eq!(tz.to_bits(), ttz.to_bits());
            assert_eq!(z.len(), tzs.len());
            for (a, b) in z.iter().zip(tzs) {
                assert_eq!(bits(*a), bits(*b));
            }
            for noise in [&tabled, &streamed] {
                noise.with_sample(k, |stz, sz| {
                    assert_eq!(tz.to_bits(), stz.to_bits());
                    assert!(z.iter().zip(sz).all(|(a, b)| bits(*a) == bits(*b)));
                });
            }
        }
        for k0 in (0..samples).step_by(LANES) {
            let (ks, _) = group_lanes(k0, samples);
            for noise in [&tabled, &streamed] {
                noise.with_group(ks, |tz, zs| {
                    for (l, &k) in ks.iter().enumerate() {
                        let (ttz, tzs) = table.sample(k);
                        assert_eq!(tz[l].to_bits(), ttz.to_bits());
                        assert!(zs[l].iter().zip(tzs).all(|(a, b)| bits(*a) == bits(*b)));
                    }
                });
            }
        }
    }
}

/// The cache hands out the table of the request's key and sizes (whichever else it holds,
/// in whatever order they were asked for).
#[test]
fn the_cache_keys_on_the_request_and_its_sizes() {
    let asks = [
        (key(100), 20, 30),
        (key(101), 20, 30),
        (key(100), 21, 30),
        (key(100), 20, 29),
        (key(100), 20, 30),
    ];
    for (k, s, n) in asks.into_iter().chain(asks.into_iter().rev()) {
        let got = noise_table(&k, s, n).expect("small enough to cache");
        assert!(got.matches(&k, s, n));
        let fresh = NoiseTable::build(k, s, n);
        assert_eq!(bits_of(&got), bits_of(&fresh));
    }
    assert!(noise_table(&key(100), NOISE_CACHE_MAX_TABLE / 2, 1).is_none());
    assert!(noise_table(&key(100), 1000, 30).is_some());
}

fn bits_of(t: &NoiseTable) -> (Vec<u64>, Vec<[u64; 3]>) {
    (
        t.target.iter().map(|x| x.to_bits()).collect(),
        t.z.iter().map(|z| bits(*z)).collect(),
    )
}
