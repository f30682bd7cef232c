//! Every WGSL module parses and validates with naga (no adapter needed).

use beliefsteer::gpu::shaders;

fn validate(m: &shaders::ShaderModule) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(&m.source)
        .map_err(|e| format!("{}: {}", m.name, e.emit_to_string(&m.source)))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .map_err(|e| format!("{}: {}", m.name, e.emit_to_string(&m.source)))?;
    Ok(module)
}

#[test]
fn every_shader_parses_and_validates() {
    for m in shaders::modules() {
        let module = validate(&m).unwrap_or_else(|e| panic!("{e}"));
        for ep in m.entry_points {
            let found = module.entry_points.iter().find(|e| e.name == *ep);
            let found = found.unwrap_or_else(|| panic!("{}: no entry point {ep}", m.name));
            assert_eq!(found.stage, naga::ShaderStage::Compute);
            assert_eq!(found.workgroup_size, [64, 1, 1], "{}::{ep}", m.name);
        }
    }
}

/// Each file also validates alone with exactly what it builds on (no hidden dependency on the
/// order of composition).
#[test]
fn each_file_validates_on_its_stated_prelude() {
    let mut cases = vec![
        ("rng".to_string(), vec![shaders::RNG]),
        ("rng+model".to_string(), vec![shaders::RNG, shaders::MODEL]),
        ("rng+draws".to_string(), vec![shaders::RNG, shaders::DRAWS]),
    ];
    // A conflict kind's functions build on the model and on the entropy's dual numbers; the
    // entry points on the model and a conflict kind.
    for g in shaders::every_kind() {
        let k = g.kind();
        let kind = g.wgsl();
        cases.push((
            format!("rng+model+{k}+entropy"),
            vec![shaders::RNG, shaders::MODEL, kind, shaders::ENTROPY],
        ));
        cases.push((
            format!("rng+model+{k}+cvar+entropy"),
            vec![
                shaders::RNG,
                shaders::MODEL,
                kind,
                shaders::CVAR,
                shaders::ENTROPY,
            ],
        ));
    }
    for (name, parts) in cases {
        let m = shaders::ShaderModule {
            name: "case",
            source: parts.join("\n"),
            entry_points: &[],
        };
        validate(&m).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

/// The bytemuck mirrors have the sizes (and, field by field, the offsets) naga gives the WGSL
/// structs.
#[test]
fn mirrors_match_the_wgsl_layouts() {
    let mut seen = 0;
    for m in shaders::modules() {
        let module = validate(&m).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        for (handle, ty) in module.types.iter() {
            let Some(name) = ty.name.as_deref() else {
                continue;
            };
            if let Some((_, size)) = beliefsteer::gpu::layout::MIRRORS
                .iter()
                .find(|(n, _)| *n == name)
            {
                assert_eq!(layouter[handle].size as usize, *size, "struct {name}");
                seen += 1;
            }
        }
    }
    assert!(seen >= beliefsteer::gpu::layout::MIRRORS.len(), "{seen}");
    // Field offsets of the uniform that carries the most.
    use beliefsteer::gpu::layout::GpuParams;
    assert_eq!(std::mem::offset_of!(GpuParams, dt), 48);
    assert_eq!(std::mem::offset_of!(GpuParams, noise), 64);
    assert_eq!(std::mem::offset_of!(GpuParams, shape), 160);
    assert_eq!(std::mem::offset_of!(GpuParams, modes), 192);
}
