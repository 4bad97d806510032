//! Our `nn` layers against PyTorch: weights, inputs, outputs, gradients and optimiser steps
//! from `tests/fixtures/nn/torch.json` (written by `tools/make_nn_fixtures.py`), to 1e-5
//! relative. No Python here.

use maal_agents::nn::{
    clip_grad_norm, loss, Activation, Adam, GruCell, Linear, Lstm, LstmState, Mlp, Parameters, RmsProp, F,
};
use ndarray::{Array1, Array2};
use serde_json::Value;

fn fixtures() -> Value {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/nn/torch.json");
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

fn vec1(v: &Value) -> Vec<F> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as F).collect()
}

fn arr1(v: &Value) -> Array1<F> {
    Array1::from(vec1(v))
}

fn arr2(v: &Value) -> Array2<F> {
    let rows: Vec<Vec<F>> = v.as_array().unwrap().iter().map(vec1).collect();
    let (r, c) = (rows.len(), rows[0].len());
    Array2::from_shape_vec((r, c), rows.concat()).unwrap()
}

fn arr3(v: &Value) -> Vec<Array2<F>> {
    v.as_array().unwrap().iter().map(arr2).collect()
}

/// `got` equals `want` to `1e-5` relative to the larger of the entry and the array's scale.
fn close(got: &[F], want: &[F], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    let scale = want.iter().fold(0.0 as F, |m, x| m.max(x.abs())).max(1e-6);
    for (i, (a, b)) in got.iter().zip(want).enumerate() {
        let tol = 1e-5 * scale.max(b.abs()) + 1e-7;
        assert!((a - b).abs() <= tol, "{what}[{i}]: ours {a}, PyTorch {b} (scale {scale})");
    }
}

fn activation(name: &str) -> Activation {
    match name {
        "relu" => Activation::Relu,
        "tanh" => Activation::Tanh,
        "elu" => Activation::Elu,
        _ => Activation::Identity,
    }
}

fn mlp_of(case: &Value, key: &str) -> Mlp {
    let layers =
        case[key].as_array().unwrap().iter().map(|wb| Linear::from_weights(arr2(&wb[0]), arr1(&wb[1]))).collect();
    Mlp {
        layers,
        hidden: activation(case["hidden"].as_str().unwrap()),
        output: activation(case["output"].as_str().unwrap()),
    }
}

fn params(net: &dyn Parameters) -> Vec<F> {
    let mut v = Vec::new();
    net.values(&mut |p| v.extend_from_slice(p));
    v
}

fn grads(net: &mut dyn Parameters) -> Vec<F> {
    let mut v = Vec::new();
    net.visit(&mut |_, g| v.extend_from_slice(g));
    v
}

fn mlp_forward_backward(case: &Value) -> Mlp {
    let mut net = mlp_of(case, "weights");
    let (x, y) = (arr2(&case["x"]), arr2(&case["y"]));
    let c = net.forward_cached(&x);
    close(c.out.as_slice().unwrap(), arr2(&case["out"]).as_slice().unwrap(), "output");
    let (l, g) = if case["loss"] == "mse" { loss::mse(&c.out, &y) } else { loss::huber(&c.out, &y) };
    let want = case["loss_value"].as_f64().unwrap();
    assert!((l - want).abs() <= 1e-5 * want.abs().max(1e-3), "loss {l} vs {want}");
    let gx = net.backward(&c, &g);
    close(gx.as_slice().unwrap(), arr2(&case["grad_x"]).as_slice().unwrap(), "grad x");
    close(&grads(&mut net), &params(&mlp_of(case, "grads")), "parameter grads");
    net
}

#[test]
fn mlp_outputs_gradients_and_adam_steps_match_pytorch() {
    let f = fixtures();
    for name in ["mlp_relu_mse", "mlp_elu_tanh_huber"] {
        let case = &f[name];
        let mut net = mlp_forward_backward(case);
        let mut opt = Adam::new(1e-2);
        opt.step(&mut net);
        close(&params(&net), &params(&mlp_of(case, "after_adam_1")), &format!("{name} after one Adam step"));
        opt.step(&mut net);
        close(&params(&net), &params(&mlp_of(case, "after_adam_2")), &format!("{name} after two Adam steps"));
    }
}

#[test]
fn rmsprop_and_gradient_clipping_match_pytorch() {
    let f = fixtures();
    let case = &f["mlp_rmsprop"];
    let mut net = mlp_forward_backward(case);
    let mut opt = RmsProp::new(1e-2).with(0.99, 1e-5);
    opt.step(&mut net);
    close(&params(&net), &params(&mlp_of(case, "after_rmsprop_1")), "after one RMSprop step");
    let norm = clip_grad_norm(&mut net, 0.5);
    let want = case["grad_norm"].as_f64().unwrap() as F;
    assert!((norm - want).abs() <= 1e-5 * want, "norm {norm} vs {want}");
    close(&grads(&mut net), &params(&mlp_of(case, "clipped_grads")), "clipped grads");
}

#[test]
fn lstm_outputs_bptt_and_adam_match_pytorch() {
    let f = fixtures();
    let c = &f["lstm"];
    let mut lstm = Lstm::from_weights(arr2(&c["w_ih"]), arr2(&c["w_hh"]), arr1(&c["b_ih"]), arr1(&c["b_hh"]));
    let xs = arr3(&c["xs"]);
    let cache = lstm.forward_seq(&xs, LstmState::zeros(xs[0].nrows(), lstm.hidden));
    for (t, (ours, theirs)) in cache.outputs.iter().zip(arr3(&c["outputs"])).enumerate() {
        close(ours.as_slice().unwrap(), theirs.as_slice().unwrap(), &format!("h[{t}]"));
    }
    let dxs = lstm.backward_seq(&cache, &arr3(&c["direction"]));
    for (t, (ours, theirs)) in dxs.iter().zip(arr3(&c["grad_xs"])).enumerate() {
        close(ours.as_slice().unwrap(), theirs.as_slice().unwrap(), &format!("dx[{t}]"));
    }
    let want: Vec<F> = [
        arr2(&c["grad_w_ih"]).into_raw_vec_and_offset().0,
        arr2(&c["grad_w_hh"]).into_raw_vec_and_offset().0,
        vec1(&c["grad_b_ih"]),
        vec1(&c["grad_b_hh"]),
    ]
    .concat();
    close(&grads(&mut lstm), &want, "LSTM parameter grads");
    Adam::new(1e-2).step(&mut lstm);
    let after = params(&lstm);
    let n_ih = arr2(&c["w_ih"]).len();
    close(&after[..n_ih], arr2(&c["after_adam_w_ih"]).as_slice().unwrap(), "w_ih after Adam");
    let n_b = vec1(&c["b_hh"]).len();
    close(&after[after.len() - n_b..], &vec1(&c["after_adam_b_hh"]), "b_hh after Adam");
}

#[test]
fn gru_cell_matches_pytorch() {
    let f = fixtures();
    let c = &f["gru"];
    let mut cell = GruCell::from_weights(arr2(&c["w_ih"]), arr2(&c["w_hh"]), arr1(&c["b_ih"]), arr1(&c["b_hh"]));
    let cache = cell.forward_cached(&arr2(&c["x"]), &arr2(&c["h"]));
    close(cache.out.as_slice().unwrap(), arr2(&c["out"]).as_slice().unwrap(), "GRU output");
    let (dx, dh) = cell.backward(&cache, &arr2(&c["direction"]));
    close(dx.as_slice().unwrap(), arr2(&c["grad_x"]).as_slice().unwrap(), "GRU dx");
    close(dh.as_slice().unwrap(), arr2(&c["grad_h"]).as_slice().unwrap(), "GRU dh");
    let g = grads(&mut cell);
    let n_ih = arr2(&c["w_ih"]).len();
    let n_hh = arr2(&c["w_hh"]).len();
    close(&g[..n_ih], arr2(&c["grad_w_ih"]).as_slice().unwrap(), "GRU dW_ih");
    close(&g[n_ih..n_ih + n_hh], arr2(&c["grad_w_hh"]).as_slice().unwrap(), "GRU dW_hh");
    let n_b = vec1(&c["b_hh"]).len();
    close(&g[g.len() - n_b..], &vec1(&c["grad_b_hh"]), "GRU db_hh");
}

#[test]
fn cross_entropy_matches_pytorch() {
    let f = fixtures();
    let c = &f["cross_entropy"];
    let targets: Vec<Option<usize>> =
        c["targets"].as_array().unwrap().iter().map(|t| Some(t.as_u64().unwrap() as usize)).collect();
    let (l, g) = loss::cross_entropy(&arr2(&c["logits"]), &targets);
    let want = c["loss"].as_f64().unwrap();
    assert!((l - want).abs() <= 1e-5 * want, "loss {l} vs {want}");
    close(g.as_slice().unwrap(), arr2(&c["grad"]).as_slice().unwrap(), "grad");
}
