//! METIS_NodeND (vendored METIS through metis-sys, unsafe FFI) vs faer AMD on the block graph
//! of g2o pose graphs: nnz(L) and faer supernodal numeric LLᵀ time (6 × 6 blocks, best of 5).
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{CholeskySymbolicParams, SymmetricOrdering, factorize_symbolic_cholesky};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Par, Side};
use std::time::Instant;

fn parse(path: &str) -> (usize, Vec<Vec<usize>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut ids = std::collections::BTreeMap::new();
    let mut edges = vec![];
    for l in text.lines() {
        let t: Vec<&str> = l.split_whitespace().collect();
        if t.is_empty() { continue; }
        if t[0].starts_with("VERTEX") { let n = ids.len(); ids.insert(t[1].parse::<i64>().unwrap(), n); }
        if t[0].starts_with("EDGE") { edges.push((t[1].parse::<i64>().unwrap(), t[2].parse::<i64>().unwrap())); }
    }
    let n = ids.len();
    let mut adj = vec![vec![]; n];
    for (a, b) in edges { let (a, b) = (ids[&a], ids[&b]); if a != b { adj[a].push(b); adj[b].push(a); } }
    for a in adj.iter_mut() { a.sort(); a.dedup(); }
    (n, adj)
}

fn amd(n: usize, adj: &[Vec<usize>]) -> Vec<usize> {
    let mut cp = vec![0]; let mut ri = vec![];
    for v in 0..n { ri.push(v); ri.extend(adj[v].iter().copied().filter(|&a| a > v)); cp.push(ri.len()); }
    let a = faer::sparse::SymbolicSparseColMatRef::new_checked(n, n, &cp, None, &ri);
    let mut p = vec![0; n]; let mut pi = vec![0; n];
    let mut mem = MemBuffer::new(faer::sparse::linalg::amd::order_maybe_unsorted_scratch::<usize>(n, ri.len()));
    faer::sparse::linalg::amd::order_maybe_unsorted(&mut p, &mut pi, a, Default::default(), MemStack::new(&mut mem)).unwrap();
    p
}

fn metis_nd(n: usize, adj: &[Vec<usize>], opts: &[(u32, i32)]) -> Vec<usize> {
    let mut xadj = vec![0i32]; let mut adjncy = vec![];
    for v in 0..n { adjncy.extend(adj[v].iter().map(|&a| a as i32)); xadj.push(adjncy.len() as i32); }
    let mut options = [0i32; 40];
    let mut nv = n as i32;
    let mut perm = vec![0i32; n]; let mut iperm = vec![0i32; n];
    unsafe {
        metis_sys::METIS_SetDefaultOptions(options.as_mut_ptr());
        for &(k, v) in opts { options[k as usize] = v; }
        let r = metis_sys::METIS_NodeND(&mut nv, xadj.as_mut_ptr(), adjncy.as_mut_ptr(), std::ptr::null_mut(), options.as_mut_ptr(), perm.as_mut_ptr(), iperm.as_mut_ptr());
        assert_eq!(r, 1);
    }
    perm.iter().map(|&p| p as usize).collect()
}

fn eval(name: &str, n: usize, adj: &[Vec<usize>], order: &[usize], tord: f64) {
    let d = 6;
    let mut rank = vec![0; n];
    for (k, &v) in order.iter().enumerate() { rank[v] = k; }
    // lower triangle in permuted order
    let mut cols: Vec<Vec<usize>> = vec![vec![]; n];
    for v in 0..n { for &a in &adj[v] { if rank[a] > rank[v] { cols[rank[v]].push(rank[a]); } } }
    for c in cols.iter_mut() { c.sort(); }
    let ns = n * d;
    let mut cp = vec![0]; let mut ri = vec![]; let mut vals = vec![];
    for b in 0..n { for k in 0..d {
        for r in k..d { ri.push(b * d + r); vals.push(if r == k { 100.0 + cols[b].len() as f64 * 10.0 } else { 0.1 }); }
        for &a in &cols[b] { for r in 0..d { ri.push(a * d + r); vals.push(-0.3 + 0.01 * ((r + k) as f64)); } }
        cp.push(ri.len());
    } }
    let pat = SymbolicSparseColMat::new_checked(ns, ns, cp, None, ri);
    let params = CholeskySymbolicParams { supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL, ..Default::default() };
    let ident: Vec<usize> = (0..ns).collect();
    let perm = faer::perm::PermRef::new_checked(&ident, &ident, ns);
    let ts = Instant::now();
    let sym = factorize_symbolic_cholesky(pat.as_ref(), Side::Lower, SymmetricOrdering::Custom(perm), params).unwrap();
    let tsym = ts.elapsed().as_secs_f64();
    let mut l = vec![0.0; sym.len_val()];
    let mut buf = MemBuffer::new(StackReq::any_of(&[sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())]));
    let a = SparseColMatRef::new(pat.as_ref(), &vals);
    let req = sym.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default());
    println!("  scratch {} bytes, L {} bytes", req.size_bytes(), sym.len_val()*8);
    let mut best = f64::INFINITY;
    for it in 0..5 {
        let t = Instant::now();
        sym.factorize_numeric_llt::<f64>(&mut l, a, Side::Lower, LltRegularization::default(), Par::Seq, MemStack::new(&mut buf), Default::default()).unwrap();
        if it == 0 { println!("  first {:.4}", t.elapsed().as_secs_f64()); }
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!("{name:24} nnzL {:9}  order {:.4}s sym {:.4}s  numfact best {:.4}s", sym.len_val(), tord, tsym, best);
}

fn main() {
    for path in std::env::args().skip(1) {
        let (n, adj) = parse(&path);
        println!("{path}: {n} vertices");
        let t = Instant::now(); let o = amd(n, &adj); let ta = t.elapsed().as_secs_f64();
        eval("amd", n, &adj, &o, ta);
        for (name, opts) in [("metis default", vec![]), ("metis ccorder", vec![(14u32, 1i32)]), ("metis nseps3", vec![(16, 3)]), ("metis compress0", vec![(13, 0)])] {
            let t = Instant::now(); let o = metis_nd(n, &adj, &opts); let tm = t.elapsed().as_secs_f64();
            eval(name, n, &adj, &o, tm);
        }
    }
}
