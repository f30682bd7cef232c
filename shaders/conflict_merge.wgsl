// The shared-lane conflict (the merge): the pressure, the step cost and their gradients, as in
// src/belief/modes.rs and src/risk/rollout.rs. `params.geom` is (line_d, 0, 0, 0). Composed
// into the evaluator's module when its pipelines are created for this kind
// (src/scenario/conflict.rs); it uses model.wgsl's and entropy.wgsl's helpers.

fn pressure(x: vec4<f32>, sh: f32, vh: f32) -> Pressure {
    var p: Pressure;
    let line_d = params.geom.x;
    let lat = sigm((x.z + x.w * params.feat0.x - line_d) / params.feat0.y);
    let adv = sigm((x.x - sh) / params.feat0.z);
    p.value = lat * adv;
    let dlat = adv * lat * (1.0 - lat) / params.feat0.y;
    let dadv = lat * adv * (1.0 - adv) / params.feat0.z;
    p.d_ego = vec4<f32>(dadv, 0.0, dlat, dlat * params.feat0.x);
    p.d_human = vec2<f32>(-dadv, 0.0);
    return p;
}

// The pressure's value alone (the rollouts' forward pass).
fn pressure_value(x: vec4<f32>, sh: f32, vh: f32) -> f32 {
    let lat = sigm((x.z + x.w * params.feat0.x - params.geom.x) / params.feat0.y);
    let adv = sigm((x.x - sh) / params.feat0.z);
    return lat * adv;
}

// One step's cost at the state after it.
fn step_cost(x: vec4<f32>, sh: f32) -> f32 {
    let eps2 = params.cost.z * params.cost.z;
    let ds = x.x - sh;
    let gap = sqrt(ds * ds + eps2) - params.body.x;
    let lane_center = 2.0 * params.geom.x;
    let w = sigm((x.z - (lane_center - params.body.y)) / params.cost.w);
    return w * exp((params.cost.x - gap) / params.cost.y);
}

fn step_cost_grad(x: vec4<f32>, sh: f32) -> CostGrad {
    var g: CostGrad;
    let eps2 = params.cost.z * params.cost.z;
    let kappa = params.cost.y;
    let ds = x.x - sh;
    let r = sqrt(ds * ds + eps2);
    let gap = r - params.body.x;
    let lane_center = 2.0 * params.geom.x;
    let w = sigm((x.z - (lane_center - params.body.y)) / params.cost.w);
    let e = exp((params.cost.x - gap) / kappa);
    let d_s = -w * e / kappa * ds / r;
    g.ego = vec4<f32>(d_s, 0.0, e * w * (1.0 - w) / params.cost.w, 0.0);
    g.sh = -d_s;
    return g;
}

// The pressure over duals (the same function as pressure_value).
fn dpressure(x0: D, x1: D, x2: D, x3: D, sh: D, vh: D) -> D {
    let lat = dsigm(dscale(daddc(dadd(x2, dscale(x3, params.feat0.x)), -params.geom.x), 1.0 / params.feat0.y));
    let adv = dsigm(dscale(dsub(x0, sh), 1.0 / params.feat0.z));
    return dmul(lat, adv);
}
