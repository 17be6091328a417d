// Phase timing of the compiled 3D step (jaxdem/engine/native/beam_kernel.cc), outside
// XLA: bench/kernel_phases.py writes a sample's arrays to DIR and builds this file with
// -DKERNEL='"path/to/beam_kernel.cc"' and the kernel's own flags.
//   kernel_phases DIR REPS [OUT]
// prints, per bond: drift, bond pass and DE reduction + kick on one thread (ns), the bond
// pass on its first 8192 bonds again and again (data in cache), and the whole pass on the
// kernel's thread pool; OUT receives f, τ, the mask, v, ω, q after one pool pass, so two
// builds can be compared.
#include KERNEL
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

template <typename X>
std::vector<X> rd(const std::string& d, const char* name, size_t count) {
  std::vector<X> v(count);
  std::ifstream f(d + "/" + name + ".bin", std::ios::binary);
  f.read(reinterpret_cast<char*>(v.data()), count * sizeof(X));
  if (!f) { std::fprintf(stderr, "kernel_phases: cannot read %s/%s.bin\n", d.c_str(), name); std::exit(2); }
  return v;
}
static double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int main(int argc, char** argv) {
  if (argc < 3) { std::fprintf(stderr, "usage: kernel_phases DIR REPS [OUT]\n"); return 2; }
  const std::string d = argv[1];
  const int reps = std::atoi(argv[2]);
  int64_t n, m, k;
  double inv_A, rb_I, rb_Jt, strength, dt, U, V;
  int64_t axis;
  { std::ifstream s(d + "/sizes.txt"); s >> n >> m >> k >> inv_A >> rb_I >> rb_Jt >> strength >> dt >> U >> V >> axis; }
  auto u = rd<double>(d, "u", 3 * n), q = rd<double>(d, "q", 4 * n), v = rd<double>(d, "v", 3 * n),
       w = rd<double>(d, "w", 3 * n);
  auto bi = rd<int32_t>(d, "bi", m), bj = rd<int32_t>(d, "bj", m), table = rd<int32_t>(d, "table", n * k);
  auto d0 = rd<double>(d, "d0", 3 * m), L0 = rd<double>(d, "L0", m), ka = rd<double>(d, "ka", m),
       kt = rd<double>(d, "kt", m), kb = rd<double>(d, "kb", m), frame = rd<double>(d, "frame", 9 * m);
  auto inv_m = rd<double>(d, "inv_m", n), inv_J = rd<double>(d, "inv_J", n);
  auto fixed = rd<uint8_t>(d, "fixed", n), moving = rd<uint8_t>(d, "moving", n), intact = rd<uint8_t>(d, "intact", m);
  std::vector<uint8_t> intact_out(m);
  std::vector<double> f0(3 * n, 0.0), tau0(3 * n, 0.0), f(3 * n), tau(3 * n), uo(3 * n), qo(4 * n),
      vo(3 * n), wo(3 * n), ends(6 * (2 * m + 1));
  Args3<double> a;
  a.intact = reinterpret_cast<const bool*>(intact.data()); a.bi = bi.data(); a.bj = bj.data();
  a.d0 = d0.data(); a.L0 = L0.data(); a.ka = ka.data(); a.kt = kt.data(); a.kb = kb.data();
  a.frame = frame.data(); a.table = table.data();
  a.inv_A = inv_A; a.rb_I = rb_I; a.rb_Jt = rb_Jt; a.strength = strength; a.breaking = true;
  a.n = n; a.m = m; a.k = k;
  a.u = uo.data(); a.q = qo.data(); a.f = f.data(); a.tau = tau.data();
  a.intact_out = reinterpret_cast<bool*>(intact_out.data()); a.ends = ends.data();
  a.u0 = u.data(); a.q0 = q.data(); a.v0 = v.data(); a.w0 = w.data(); a.f0 = f0.data(); a.tau0 = tau0.data();
  a.inv_m = inv_m.data(); a.inv_J = inv_J.data();
  a.fixed = reinterpret_cast<const bool*>(fixed.data()); a.moving = reinterpret_cast<const bool*>(moving.data());
  a.axis = axis; a.dt = dt; a.U = U; a.V = V;
  a.u_out = uo.data(); a.q_out = qo.data(); a.v_out = vo.data(); a.w_out = wo.data();
  // the zero entries the DE pass reads for padded table slots, as run_pass writes them:
  // record M (one 9-value record a bond) or row 2M (a 6-value row per end, before the
  // fourth pass); zeroing both is harmless, the bond pass then overwrites the other
  auto pad = [&] {
    std::fill(ends.begin() + 9 * m, ends.begin() + 9 * m + 9, 0.0);
    std::fill(ends.begin() + 12 * m, ends.begin() + 12 * m + 6, 0.0);
  };
  double t_drift = 1e9, t_bonds = 1e9, t_de = 1e9, t_cache = 1e9, t_pool = 1e9;
  for (int r = 0; r < reps; ++r) {  // every pass starts from the same inputs (outputs are separate)
    const double t0 = now();
    drift(a, 0, n);
    const double t1 = now();
    pad();
    bonds(a, 0, m);
    const double t2 = now();
    particles(a, 0, n);
    const double t3 = now();
    t_drift = std::min(t_drift, t1 - t0); t_bonds = std::min(t_bonds, t2 - t1); t_de = std::min(t_de, t3 - t2);
  }
  const int64_t mc = std::min<int64_t>(8192, m);
  for (int r = 0; r < 40 * reps; ++r) {
    const double t0 = now();
    bonds(a, 0, mc);
    t_cache = std::min(t_cache, now() - t0);
  }
  for (int r = 0; r < reps; ++r) {
    const double t0 = now();
    run_pass(a);
    t_pool = std::min(t_pool, now() - t0);
  }
  int64_t broken = 0;
  for (auto x : intact_out) broken += !x;
  std::printf("drift %.2f bonds %.2f reduce %.2f one_thread %.2f in_cache_bonds %.2f pool %.2f broken %ld\n",
              1e9 * t_drift / m, 1e9 * t_bonds / m, 1e9 * t_de / m, 1e9 * (t_drift + t_bonds + t_de) / m,
              1e9 * t_cache / mc, 1e9 * t_pool / m, static_cast<long>(broken));
  if (argc > 3) {
    std::ofstream o(argv[3], std::ios::binary);
    auto put = [&](const void* p, size_t bytes) { o.write(static_cast<const char*>(p), bytes); };
    put(f.data(), 8 * 3 * n); put(tau.data(), 8 * 3 * n); put(intact_out.data(), m);
    put(vo.data(), 8 * 3 * n); put(wo.data(), 8 * 3 * n); put(qo.data(), 8 * 4 * n);
  }
  return 0;
}
