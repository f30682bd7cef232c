// The crossing conflict (the intersection): the pressure, the step cost and their gradients,
// as in src/belief/modes.rs and src/risk/rollout.rs. `params.geom` is the zones relative to
// their entries, (0, ego exit, 0, human exit). Composed into the evaluator's module when its
// pipelines are created for this kind (src/scenario/conflict.rs); it uses model.wgsl's and
// entropy.wgsl's helpers.

fn pressure(x: vec4<f32>, sh: f32, vh: f32) -> Pressure {
    var p: Pressure;
    let c2 = params.feat1.z * params.feat1.z;
    let qe = sqrt(x.y * x.y + c2);
    let qh = sqrt(vh * vh + c2);
    let te = (params.geom.x - x.x) / qe;
    let th = (params.geom.z - sh) / qh;
    let adv = sigm((th - te) / params.feat0.w);
    let near = sigm((params.feat1.x - te) / params.feat1.y);
    let ego_in = sigm(params.geom.y - x.x);
    let human_in = sigm(params.geom.w - sh);
    let cx = params.feat1.w;
    p.value = adv * near * ego_in * human_in * cx;
    let dadv = adv * (1.0 - adv) / params.feat0.w;
    let dnear = near * (1.0 - near) / params.feat1.y;
    let gates = cx * ego_in * human_in;
    let d_te = gates * (-near * dadv - adv * dnear);
    let d_th = gates * near * dadv;
    let d_ein = -cx * adv * near * human_in * ego_in * (1.0 - ego_in);
    let d_hin = -cx * adv * near * ego_in * human_in * (1.0 - human_in);
    let dte_ds = -1.0 / qe;
    let dte_dv = -te * x.y / (qe * qe);
    let dth_ds = -1.0 / qh;
    let dth_dv = -th * vh / (qh * qh);
    p.d_ego = vec4<f32>(d_te * dte_ds + d_ein, d_te * dte_dv, 0.0, 0.0);
    p.d_human = vec2<f32>(d_th * dth_ds + d_hin, d_th * dth_dv);
    return p;
}

// The pressure's value alone (the rollouts' forward pass).
fn pressure_value(x: vec4<f32>, sh: f32, vh: f32) -> f32 {
    let c2 = params.feat1.z * params.feat1.z;
    let te = (params.geom.x - x.x) / sqrt(x.y * x.y + c2);
    let th = (params.geom.z - sh) / sqrt(vh * vh + c2);
    let adv = sigm((th - te) / params.feat0.w);
    let near = sigm((params.feat1.x - te) / params.feat1.y);
    return adv * near * sigm(params.geom.y - x.x) * sigm(params.geom.w - sh) * params.feat1.w;
}

// A footprint's overlap with the conflict square, the smooth indicator of its centre's offset d
// from the zone's centre inside +- half (value, derivative in d).
fn inside(d: f32, half: f32) -> vec2<f32> {
    let ks = params.cost.w;
    let a = sigm((d + half) / ks);
    let b = sigm((half - d) / ks);
    return vec2<f32>(a * b, a * b * (b - a) / ks);
}

// One step's cost at the state after it: the clearance's exponential, weighted by both
// footprints' overlap with the conflict square.
fn step_cost(x: vec4<f32>, sh: f32) -> f32 {
    let eps2 = params.cost.z * params.cost.z;
    let de = x.x - 0.5 * (params.geom.x + params.geom.y);
    let dh = sh - 0.5 * (params.geom.z + params.geom.w);
    let gap = sqrt(de * de + dh * dh + eps2) - 0.5 * (params.body.x + params.body.y);
    let w = inside(de, 0.5 * (params.geom.y - params.geom.x)).x * inside(dh, 0.5 * (params.geom.w - params.geom.z)).x;
    return w * exp((params.cost.x - gap) / params.cost.y);
}

fn step_cost_grad(x: vec4<f32>, sh: f32) -> CostGrad {
    var g: CostGrad;
    let eps2 = params.cost.z * params.cost.z;
    let kappa = params.cost.y;
    let de = x.x - 0.5 * (params.geom.x + params.geom.y);
    let dh = sh - 0.5 * (params.geom.z + params.geom.w);
    let r = sqrt(de * de + dh * dh + eps2);
    let c = exp((params.cost.x - (r - 0.5 * (params.body.x + params.body.y))) / kappa);
    let oe = inside(de, 0.5 * (params.geom.y - params.geom.x));
    let oh = inside(dh, 0.5 * (params.geom.w - params.geom.z));
    let w = oe.x * oh.x;
    g.ego = vec4<f32>(-w * c / kappa * de / r + c * oe.y * oh.x, 0.0, 0.0, 0.0);
    g.sh = -w * c / kappa * dh / r + c * oe.x * oh.y;
    return g;
}

// The pressure over duals (the same function as pressure_value).
fn dpressure(x0: D, x1: D, x2: D, x3: D, sh: D, vh: D) -> D {
    let c2 = params.feat1.z * params.feat1.z;
    let te = ddiv(daddc(dscale(x0, -1.0), params.geom.x), dsqrt(daddc(dmul(x1, x1), c2)));
    let th = ddiv(daddc(dscale(sh, -1.0), params.geom.z), dsqrt(daddc(dmul(vh, vh), c2)));
    let adv = dsigm(dscale(dsub(th, te), 1.0 / params.feat0.w));
    let near = dsigm(dscale(daddc(dscale(te, -1.0), params.feat1.x), 1.0 / params.feat1.y));
    let ego_in = dsigm(daddc(dscale(x0, -1.0), params.geom.y));
    let human_in = dsigm(daddc(dscale(sh, -1.0), params.geom.w));
    return dscale(dmul(dmul(dmul(adv, near), ego_in), human_in), params.feat1.w);
}
