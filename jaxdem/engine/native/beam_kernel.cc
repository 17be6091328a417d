// The velocity-Verlet step of jaxdem.engine.step (drift, beam forces with masked
// breaking, table reduction, kick, the boundary's prescribed DOFs) and the force pass alone, as
// XLA FFI custom calls for the CPU. Same arithmetic as jaxdem.dims.two.bond_law and
// jaxdem.engine.forces (the polynomial atan2, the masks), with two changes that only move
// round-off: FMA contraction and one reciprocal shared by 1/L and 1/(L + L0).
// Why it is faster than XLA's code for the same law: one pass over the bonds keeps each
// bond's intermediates in registers and vectorises the law (XLA CPU materialises them
// between ≈ 10 fusions), and one call per step (XLA launched each small DE-side fusion on
// its thread pool). Phases — drift (DEs), bonds, reduction + kick (DEs) — are split in
// chunks over the caller and a small pool of spinning workers (class Pool); the chunks
// change who computes an entry, never how, so results do not depend on the threads.
//
// Built at first use by jaxdem/engine/native/__init__.py (g++ -O3 -march=native).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <thread>
#include <type_traits>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr double kPi = 3.141592653589793;
constexpr double kTanPi8 = 0.41421356237309503;  // math.tan(math.pi / 8)
// atan(z)/z = sum c_k z^(2k) on |z| <= tan(pi/8): jaxdem/beam.py _ATAN_COEF
constexpr double kAtan[11] = {1.0, -0.3333333333332858, 0.19999999998882076,
                              -0.14285714182978565, 0.11111106255995819,
                              -0.09090774712795827, 0.07689975128569665,
                              -0.06640410811535268, 0.056892235017660546,
                              -0.043504452574300106, 0.021163217481242648};

template <typename T>
inline T atan2_poly(T y, T x) {  // jaxdem.dims.two.atan2, branch-free
  const bool steep = std::fabs(y) > std::fabs(x);
  const T num = steep ? -x : y;
  const T den = steep ? y : x;
  const bool big = std::fabs(num) > T(kTanPi8) * std::fabs(den);
  const T s = ((num < 0) == (den < 0)) ? T(1) : T(-1);
  const T z = (big ? num - s * den : num) / (big ? den + s * num : (den == 0 ? T(1) : den));
  const T w = z * z;
  T p = T(kAtan[10]);
  for (int k = 9; k >= 0; --k) p = p * w + T(kAtan[k]);
  const T base = steep ? std::copysign(T(kPi / 2), y) : (x < 0 ? std::copysign(T(kPi), y) : T(0));
  return (base + (big ? s * T(kPi / 4) : T(0))) + z * p;
}

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#else
  std::this_thread::yield();
#endif
}

template <typename T>
inline T wrap_angle(T a) {  // a − 2π round(a / 2π), round half to even like jnp.round
  return a - T(2.0 * kPi) * std::nearbyint(a * T(0.5 / kPi));
}

template <typename T>
struct Args {
  const T* u;      // (N, 2)
  const T* theta;  // (N,)
  const bool* intact;
  const int32_t* bi;
  const int32_t* bj;
  const T* d0;  // (M, 2)
  const T* L0;
  const T* ka;  // E A / L0
  const T* kb;  // 2 E I / L0
  const int32_t* table;  // (N, K) into the 2M ends, pad 2M
  T inv_A, rb_I, strength;
  bool breaking;
  int64_t n, m, k;
  T* f;        // (N, 2)
  T* tau;      // (N,)
  bool* intact_out;
  T* ends;     // (2M + 1, 3) [fx, fy, moment] of every bond end, then a zero row
  // the velocity-Verlet step only (null for the force pass): state before the step, the
  // DE constants, and the outputs u, θ (written by drift, read by bonds), v, ω
  const T *u0 = nullptr, *th0 = nullptr, *v0 = nullptr, *w0 = nullptr, *f0 = nullptr,
          *tau0 = nullptr, *inv_m = nullptr, *inv_J = nullptr;
  const bool *fixed = nullptr, *moving = nullptr;  // the boundary's prescribed DEs
  int64_t axis = 0;  // the prescribed translation component
  T dt = 0, U = 0, V = 0;
  T *u_out = nullptr, *th_out = nullptr, *v_out = nullptr, *w_out = nullptr;
  T* energy = nullptr;  // the energy pass only: U of every bond (M,), unmasked
};

// Half kick and drift of DEs [lo, hi) (jaxdem.engine.step, same operation order): v½, ω½
// are kept in v_out, w_out; the `axis` component of the fixed DEs is prescribed
// (U on the moving ones, 0 on the others).
template <typename T>
void drift(const Args<T>& a, int64_t lo, int64_t hi) {
  const T h = T(0.5) * a.dt;
  for (int64_t p = lo; p < hi; ++p) {
    const T vx = a.v0[2 * p] + h * a.f0[2 * p] * a.inv_m[p];
    const T vy = a.v0[2 * p + 1] + h * a.f0[2 * p + 1] * a.inv_m[p];
    const T w = a.w0[p] + h * a.tau0[p] * a.inv_J[p];
    a.v_out[2 * p] = vx;
    a.v_out[2 * p + 1] = vy;
    a.w_out[p] = w;
    const T ux = a.u0[2 * p] + a.dt * vx, uy = a.u0[2 * p + 1] + a.dt * vy;
    const T pu = a.moving[p] ? a.U : T(0);
    a.u_out[2 * p] = (a.fixed[p] && a.axis == 0) ? pu : ux;
    a.u_out[2 * p + 1] = (a.fixed[p] && a.axis == 1) ? pu : uy;
    a.th_out[p] = a.th0[p] + a.dt * w;
  }
}

// Bonds in blocks of kBlock: a scalar loop gathers the DE data into contiguous columns,
// then a branch-free loop (selects only) on those columns, which GCC vectorises, and a
// loop that writes the end loads.
constexpr int64_t kBlock = 256;

template <typename T, bool BREAK>
void bonds_impl(const Args<T>& a, int64_t lo, int64_t hi) {
  using Mask = std::conditional_t<sizeof(T) == 8, int64_t, int32_t>;
  const T* __restrict u = a.u;
  const T* __restrict th = a.theta;
  const int32_t* __restrict bi = a.bi;
  const int32_t* __restrict bj = a.bj;
  const T inv_A = a.inv_A, rb_I = a.rb_I, strength = a.strength;
  alignas(64) T gx[kBlock], gy[kBlock], gti[kBlock], gtj[kBlock];
  alignas(64) T ofx[kBlock], ofy[kBlock], omi[kBlock], omj[kBlock], osig[kBlock];
  for (int64_t b0 = lo; b0 < hi; b0 += kBlock) {
    const int64_t nb = std::min(kBlock, hi - b0);
    for (int64_t k = 0; k < nb; ++k) {
      const int64_t i = bi[b0 + k], j = bj[b0 + k];
      gx[k] = u[2 * j] - u[2 * i];
      gy[k] = u[2 * j + 1] - u[2 * i + 1];
      gti[k] = th[i];
      gtj[k] = th[j];
    }
    const T* __restrict d0 = a.d0 + 2 * b0;
    const T* __restrict L0v = a.L0 + b0;
    const T* __restrict ka = a.ka + b0;
    const T* __restrict kb = a.kb + b0;
    // bytes, not bool: GCC does not vectorise bool loads, stores or arithmetic
    const uint8_t* __restrict intact = reinterpret_cast<const uint8_t*>(a.intact + b0);
    uint8_t* __restrict out = reinterpret_cast<uint8_t*>(a.intact_out + b0);
#pragma GCC ivdep
    for (int64_t k = 0; k < nb; ++k) {
      const T dux = gx[k], duy = gy[k];
      const T d0x = d0[2 * k], d0y = d0[2 * k + 1], L0 = L0v[k];
      const T dx = d0x + dux, dy = d0y + duy;
      const T L = std::sqrt(dx * dx + dy * dy);
      const T S = L + L0;
      const T q = T(1) / (L * S);  // one division for 1/L and 1/(L + L0): ≈ 2 ulp, not 0.5
      const T ext = (T(2) * (d0x * dux + d0y * duy) + (dux * dux + duy * duy)) * (L * q);
      const T beta = atan2_poly(d0x * duy - d0y * dux, d0x * dx + d0y * dy);
      const T phi_i = wrap_angle(gti[k] - beta), phi_j = wrap_angle(gtj[k] - beta);
      const T N = ka[k] * ext;
      const T Mi = kb[k] * (T(2) * phi_i + phi_j);
      const T Mj = kb[k] * (phi_i + T(2) * phi_j);
      const T inv_L = S * q;
      const T V = (Mi + Mj) * inv_L;
      const T fx = (-N * dx - V * dy) * inv_L, fy = (V * dx - N * dy) * inv_L;
      ofx[k] = fx;
      ofy[k] = fy;
      omi[k] = Mi;
      omj[k] = Mj;
      if constexpr (BREAK) {  // σ_eq before the max(·, 0)
        const T aMi = std::fabs(Mi), aMj = std::fabs(Mj);
        osig[k] = N * inv_A + (aMi > aMj ? aMi : aMj) * rb_I;
      }
    }
    T* __restrict ei = a.ends + 3 * b0;
    T* __restrict ej = a.ends + 3 * (a.m + b0);
    for (int64_t k = 0; k < nb; ++k) {
      Mask ok = intact[k];  // an integer as wide as T, so that the loop vectorises
      if constexpr (BREAK)  // max(σ_eq, 0) <= σ_B^f; a NaN σ_eq breaks the bond, as in JAX
        ok = ok & static_cast<Mask>((osig[k] <= strength) | (osig[k] < T(0)));
      out[k] = static_cast<uint8_t>(ok);
      const T fx = ok ? ofx[k] : T(0), fy = ok ? ofy[k] : T(0);
      const T mi = ok ? omi[k] : T(0), mj = ok ? omj[k] : T(0);
      ei[3 * k] = -fx; ei[3 * k + 1] = -fy; ei[3 * k + 2] = -mi;
      ej[3 * k] = fx;  ej[3 * k + 1] = fy;  ej[3 * k + 2] = -mj;
    }
  }
}

// Bond energies U = ½ k_a ext² + k_b (φ_i² + φ_i φ_j + φ_j²) (jaxdem.dims.two.bond_energy_law).
template <typename T>
void energies(const Args<T>& a, int64_t lo, int64_t hi) {
  const T* __restrict u = a.u;
  const T* __restrict th = a.theta;
  T* __restrict out = a.energy;
  for (int64_t b = lo; b < hi; ++b) {
    const int64_t i = a.bi[b], j = a.bj[b];
    const T dux = u[2 * j] - u[2 * i], duy = u[2 * j + 1] - u[2 * i + 1];
    const T d0x = a.d0[2 * b], d0y = a.d0[2 * b + 1];
    const T dx = d0x + dux, dy = d0y + duy;
    const T L = std::sqrt(dx * dx + dy * dy);
    const T ext = (T(2) * (d0x * dux + d0y * duy) + (dux * dux + duy * duy)) / (L + a.L0[b]);
    const T beta = atan2_poly(d0x * duy - d0y * dux, d0x * dx + d0y * dy);
    const T phi_i = wrap_angle(th[i] - beta), phi_j = wrap_angle(th[j] - beta);
    out[b] = T(0.5) * a.ka[b] * ext * ext + a.kb[b] * (phi_i * phi_i + phi_i * phi_j + phi_j * phi_j);
  }
}

template <typename T>
void bonds(const Args<T>& a, int64_t lo, int64_t hi) {
  if (a.energy) energies(a, lo, hi);
  else if (a.breaking) bonds_impl<T, true>(a, lo, hi);
  else bonds_impl<T, false>(a, lo, hi);
}

template <typename T>
void particles(const Args<T>& a, int64_t lo, int64_t hi) {
  for (int64_t p = lo; p < hi; ++p) {
    const int32_t* row = a.table + p * a.k;
    T sx = 0, sy = 0, sm = 0;
    for (int64_t s = 0; s < a.k; ++s) {
      const T* e = a.ends + 3 * static_cast<int64_t>(row[s]);
      sx += e[0]; sy += e[1]; sm += e[2];
    }
    a.f[2 * p] = sx; a.f[2 * p + 1] = sy; a.tau[p] = sm;
    if (a.v_out) {  // second half kick; the axis component of the fixed DEs: V / 0
      const T h = T(0.5) * a.dt;
      const T vx = a.v_out[2 * p] + h * sx * a.inv_m[p];
      const T vy = a.v_out[2 * p + 1] + h * sy * a.inv_m[p];
      const T pv = a.moving[p] ? a.V : T(0);
      a.v_out[2 * p] = (a.fixed[p] && a.axis == 0) ? pv : vx;
      a.v_out[2 * p + 1] = (a.fixed[p] && a.axis == 1) ? pv : vy;
      a.w_out[p] = a.w_out[p] + h * sm * a.inv_J[p];
    }
  }
}

std::atomic<int64_t> g_ns{0}, g_calls{0};  // time inside the force pass (bench/step.py)

// Work shared by the caller and the pool's workers: chunks are claimed from atomic
// counters, so any order of arrival finishes — a worker that wakes late just finds
// fewer chunks (or none) left, and the caller never waits for one that has not started.
template <typename T>
struct Shared {
  const Args<T>* a;
  int64_t bond_chunk, de_chunk, n_bond_chunks, n_de_chunks, n_drift_chunks;
  std::atomic<int64_t> next_drift{0}, drift_done{0}, next_bond{0}, bonds_done{0}, next_de{0};

  static void run(void* self) { static_cast<Shared*>(self)->work(); }
  void work() {
    for (int64_t c; (c = next_drift.fetch_add(1)) < n_drift_chunks;) {
      drift(*a, c * de_chunk, std::min(a->n, (c + 1) * de_chunk));
      drift_done.fetch_add(1, std::memory_order_release);
    }
    while (drift_done.load(std::memory_order_acquire) < n_drift_chunks) cpu_relax();
    for (int64_t c; (c = next_bond.fetch_add(1)) < n_bond_chunks;) {
      bonds(*a, c * bond_chunk, std::min(a->m, (c + 1) * bond_chunk));
      bonds_done.fetch_add(1, std::memory_order_release);
    }
    while (bonds_done.load(std::memory_order_acquire) < n_bond_chunks) cpu_relax();
    for (int64_t c; (c = next_de.fetch_add(1)) < n_de_chunks;)
      particles(*a, c * de_chunk, std::min(a->n, (c + 1) * de_chunk));
  }
};

// A persistent pool of $JAXDEM_NATIVE_THREADS − 1 workers (default: one per core, less
// the caller). Between calls a worker spins for $JAXDEM_NATIVE_SPIN_US µs (default 1000,
// longer than the rest of a step) before it sleeps: waking a sleeping thread took longer
// than a whole force pass on this VM, so without the spin the second core never joined
// (measured: XLA's own pool, and OpenMP with its default wait policy, both ran the pass
// on ≈ one core). One call at a time uses the pool; a concurrent one runs alone.
class Pool {
 public:
  static Pool& get() {
    static Pool* pool = new Pool();  // never destroyed: workers are detached
    return *pool;
  }

  void run(void (*fn)(void*), void* arg) {
    if (n_workers_ == 0 || busy_.test_and_set(std::memory_order_acquire)) {
      fn(arg);
      return;
    }
    fn_ = fn;
    arg_ = arg;
    open_.store(true);
    gen_.fetch_add(1, std::memory_order_acq_rel);
    if (sleeping_.load() > 0) {
      std::lock_guard<std::mutex> lk(mu_);
      cv_.notify_all();
    }
    fn(arg);
    open_.store(false);
    while (entered_.load() != exited_.load()) cpu_relax();
    busy_.clear(std::memory_order_release);
  }

 private:
  Pool() {
    const char* e = std::getenv("JAXDEM_NATIVE_THREADS");
    int k = e ? std::atoi(e) : static_cast<int>(std::thread::hardware_concurrency());
    const char* sp = std::getenv("JAXDEM_NATIVE_SPIN_US");
    spin_ = std::chrono::microseconds(sp ? std::atoi(sp) : 1000);
    n_workers_ = k > 1 ? k - 1 : 0;
    for (int w = 0; w < n_workers_; ++w) std::thread([this] { loop(); }).detach();
  }

  void loop() {
    uint64_t seen = gen_.load();
    for (;;) {
      uint64_t g;
      auto t0 = std::chrono::steady_clock::now();
      while ((g = gen_.load(std::memory_order_acquire)) == seen) {
        if (std::chrono::steady_clock::now() - t0 < spin_) {
          std::this_thread::yield();  // gives the core to XLA's threads between passes
          continue;
        }
        std::unique_lock<std::mutex> lk(mu_);
        sleeping_.fetch_add(1);
        cv_.wait(lk, [&] { return gen_.load() != seen; });
        sleeping_.fetch_sub(1);
        t0 = std::chrono::steady_clock::now();
      }
      seen = g;
      entered_.fetch_add(1);
      if (open_.load()) fn_.load()(arg_.load());  // written before open_ and gen_
      exited_.fetch_add(1);
    }
  }

  int n_workers_ = 0;
  std::chrono::microseconds spin_{1000};
  std::atomic_flag busy_ = ATOMIC_FLAG_INIT;
  std::atomic<uint64_t> gen_{0};
  std::atomic<bool> open_{false};
  std::atomic<int> entered_{0}, exited_{0}, sleeping_{0};
  std::atomic<void (*)(void*)> fn_{nullptr};
  std::atomic<void*> arg_{nullptr};
  std::mutex mu_;
  std::condition_variable cv_;
};

template <typename T>
void run_pass(Args<T>& a) {
  if (a.ends) {
    T* pad = a.ends + 3 * 2 * a.m;
    pad[0] = pad[1] = pad[2] = T(0);
  }
  Shared<T> sh;
  sh.a = &a;
  sh.bond_chunk = 2048;
  sh.de_chunk = 1024;
  sh.n_bond_chunks = (a.m + sh.bond_chunk - 1) / sh.bond_chunk;
  sh.n_de_chunks = a.energy ? 0 : (a.n + sh.de_chunk - 1) / sh.de_chunk;
  sh.n_drift_chunks = a.v_out ? sh.n_de_chunks : 0;
  const auto t0 = std::chrono::steady_clock::now();
  Pool::get().run(&Shared<T>::run, &sh);
  g_ns.fetch_add(std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::steady_clock::now() - t0).count(), std::memory_order_relaxed);
  g_calls.fetch_add(1, std::memory_order_relaxed);
}

// Under vmap (vmap_method="broadcast_all") every operand gets the same leading batch
// dimensions: B members, one after another, each split over the threads as usual.
// Per-member sizes come from the trailing dimension(s); every operand must hold B × its
// per-member count.
struct Batch {
  int64_t B = 1, n = 0, m = 0, k = 0;
  bool ok = true;
  void check(int64_t count, int64_t per) { ok = ok && count == B * per; }
};

template <typename ThetaBuf, typename L0Buf>
Batch batch_of(const ThetaBuf& theta, const L0Buf& L0) {
  Batch bt;
  const auto td = theta.dimensions();
  bt.n = td.size() ? td[td.size() - 1] : 1;
  bt.B = bt.n ? theta.element_count() / bt.n : 1;
  const auto ld = L0.dimensions();
  bt.m = ld.size() ? ld[ld.size() - 1] : 1;
  return bt;
}

template <typename T, typename Buf>
T* member(Buf& buf, int64_t b, int64_t per) { return buf.typed_data() + b * per; }
template <typename T, typename Buf>
T* member(Buf* buf, int64_t b, int64_t per) { return buf->typed_data() + b * per; }

// The bond-pass arguments of member b (u, θ: where that member's bonds read them).
template <typename T, typename F, typename P, typename I, typename RF, typename RP>
Args<T> member_args(const T* u, const T* th, const P& intact, const I& bi, const I& bj,
                    const F& d0, const F& L0, const F& ka, const F& kb, const I& table,
                    const T* sc, bool breaking, const Batch& bt, int64_t b, RF* f, RF* tau,
                    RP* intact_out, RF* ends) {
  const int64_t n = bt.n, m = bt.m;
  return Args<T>{u, th, member<const bool>(intact, b, m), member<const int32_t>(bi, b, m),
                 member<const int32_t>(bj, b, m), member<const T>(d0, b, 2 * m),
                 member<const T>(L0, b, m), member<const T>(ka, b, m), member<const T>(kb, b, m),
                 member<const int32_t>(table, b, n * bt.k), sc[0], sc[1], sc[2], breaking, n, m,
                 bt.k, member<T>(f, b, 2 * n), member<T>(tau, b, n),
                 member<bool>(intact_out, b, m), member<T>(ends, b, 3 * (2 * m + 1))};
}

// Forces of the configuration (u, θ): scalars = [1/A, R_B/I, σ_B^f].
template <ffi::DataType DT>
ffi::Error Forces(ffi::Buffer<DT> u, ffi::Buffer<DT> theta,
                  ffi::Buffer<ffi::PRED> intact, ffi::Buffer<ffi::S32> bi,
                  ffi::Buffer<ffi::S32> bj, ffi::Buffer<DT> d0, ffi::Buffer<DT> L0,
                  ffi::Buffer<DT> ka, ffi::Buffer<DT> kb, ffi::Buffer<ffi::S32> table,
                  ffi::Buffer<DT> scalars, bool breaking, ffi::ResultBuffer<DT> f,
                  ffi::ResultBuffer<DT> tau, ffi::ResultBuffer<ffi::PRED> intact_out,
                  ffi::ResultBuffer<DT> ends) {
  using T = ffi::NativeType<DT>;
  Batch bt = batch_of(theta, L0);
  const int64_t n = bt.n, m = bt.m;
  const auto tdims = table.dimensions();
  bt.k = tdims.size() >= 2 ? tdims[tdims.size() - 1] : 0;
  bt.check(u.element_count(), 2 * n); bt.check(intact.element_count(), m);
  bt.check(bi.element_count(), m); bt.check(bj.element_count(), m);
  bt.check(d0.element_count(), 2 * m); bt.check(ka.element_count(), m);
  bt.check(kb.element_count(), m); bt.check(table.element_count(), n * bt.k);
  bt.check(scalars.element_count(), 3); bt.check(f->element_count(), 2 * n);
  bt.check(tau->element_count(), n);
  bt.check(intact_out->element_count(), m); bt.check(ends->element_count(), 3 * (2 * m + 1));
  if (!bt.ok || bt.k == 0)
    return ffi::Error::InvalidArgument("jaxdem beam kernel: inconsistent shapes");
  for (int64_t b = 0; b < bt.B; ++b) {
    Args<T> a = member_args<T>(member<const T>(u, b, 2 * n), member<const T>(theta, b, n),
                               intact, bi, bj, d0, L0, ka, kb, table,
                               member<const T>(scalars, b, 3), breaking, bt, b, &*f, &*tau,
                               &*intact_out, &*ends);
    run_pass(a);
  }
  return ffi::Error::Success();
}

// One velocity-Verlet step (jaxdem.engine.step.step): scalars = [1/A, R_B/I, σ_B^f, Δt,
// U(t + Δt), V(t + Δt)].
template <ffi::DataType DT>
ffi::Error Step(ffi::Buffer<DT> u, ffi::Buffer<DT> theta, ffi::Buffer<DT> v,
                ffi::Buffer<DT> omega, ffi::Buffer<DT> f0, ffi::Buffer<DT> tau0,
                ffi::Buffer<ffi::PRED> intact, ffi::Buffer<ffi::S32> bi,
                ffi::Buffer<ffi::S32> bj, ffi::Buffer<DT> d0, ffi::Buffer<DT> L0,
                ffi::Buffer<DT> ka, ffi::Buffer<DT> kb, ffi::Buffer<ffi::S32> table,
                ffi::Buffer<DT> inv_m, ffi::Buffer<DT> inv_J, ffi::Buffer<ffi::PRED> fixed,
                ffi::Buffer<ffi::PRED> moving, ffi::Buffer<DT> scalars, bool breaking,
                int64_t axis,
                ffi::ResultBuffer<DT> u_out, ffi::ResultBuffer<DT> th_out,
                ffi::ResultBuffer<DT> v_out, ffi::ResultBuffer<DT> w_out,
                ffi::ResultBuffer<DT> f, ffi::ResultBuffer<DT> tau,
                ffi::ResultBuffer<ffi::PRED> intact_out, ffi::ResultBuffer<DT> ends) {
  using T = ffi::NativeType<DT>;
  Batch bt = batch_of(theta, L0);
  const int64_t n = bt.n, m = bt.m;
  const auto tdims = table.dimensions();
  bt.k = tdims.size() >= 2 ? tdims[tdims.size() - 1] : 0;
  bt.check(u.element_count(), 2 * n); bt.check(v.element_count(), 2 * n);
  bt.check(omega.element_count(), n); bt.check(f0.element_count(), 2 * n);
  bt.check(tau0.element_count(), n); bt.check(intact.element_count(), m);
  bt.check(bi.element_count(), m); bt.check(bj.element_count(), m);
  bt.check(d0.element_count(), 2 * m); bt.check(ka.element_count(), m);
  bt.check(kb.element_count(), m); bt.check(table.element_count(), n * bt.k);
  bt.check(inv_m.element_count(), n); bt.check(inv_J.element_count(), n);
  bt.check(fixed.element_count(), n); bt.check(moving.element_count(), n);
  bt.check(scalars.element_count(), 6); bt.check(u_out->element_count(), 2 * n);
  bt.check(th_out->element_count(), n);
  bt.check(v_out->element_count(), 2 * n); bt.check(w_out->element_count(), n);
  bt.check(f->element_count(), 2 * n);
  bt.check(tau->element_count(), n); bt.check(intact_out->element_count(), m);
  bt.check(ends->element_count(), 3 * (2 * m + 1));
  if (!bt.ok || bt.k == 0)
    return ffi::Error::InvalidArgument("jaxdem beam kernel: inconsistent shapes");
  if (axis < 0 || axis > 1)
    return ffi::Error::InvalidArgument("jaxdem beam kernel: the prescribed axis must be 0 or 1");
  for (int64_t b = 0; b < bt.B; ++b) {
    const T* sc = member<const T>(scalars, b, 6);
    // the bond pass reads the drifted u, θ (u_out, th_out), written by the drift phase
    Args<T> a = member_args<T>(member<const T>(&*u_out, b, 2 * n),
                               member<const T>(&*th_out, b, n), intact, bi, bj, d0, L0, ka, kb,
                               table, sc, breaking, bt, b, &*f, &*tau, &*intact_out, &*ends);
    a.u0 = member<const T>(u, b, 2 * n); a.th0 = member<const T>(theta, b, n);
    a.v0 = member<const T>(v, b, 2 * n); a.w0 = member<const T>(omega, b, n);
    a.f0 = member<const T>(f0, b, 2 * n); a.tau0 = member<const T>(tau0, b, n);
    a.inv_m = member<const T>(inv_m, b, n); a.inv_J = member<const T>(inv_J, b, n);
    a.fixed = member<const bool>(fixed, b, n); a.moving = member<const bool>(moving, b, n);
    a.axis = axis;
    a.dt = sc[3]; a.U = sc[4]; a.V = sc[5];
    a.u_out = member<T>(&*u_out, b, 2 * n); a.th_out = member<T>(&*th_out, b, n);
    a.v_out = member<T>(&*v_out, b, 2 * n); a.w_out = member<T>(&*w_out, b, n);
    run_pass(a);
  }
  return ffi::Error::Success();
}

// Unmasked energy of every bond at (u, θ), for the strain-energy records.
template <ffi::DataType DT>
ffi::Error Energy(ffi::Buffer<DT> u, ffi::Buffer<DT> theta, ffi::Buffer<ffi::S32> bi,
                  ffi::Buffer<ffi::S32> bj, ffi::Buffer<DT> d0, ffi::Buffer<DT> L0,
                  ffi::Buffer<DT> ka, ffi::Buffer<DT> kb, ffi::ResultBuffer<DT> energy) {
  using T = ffi::NativeType<DT>;
  Batch bt = batch_of(theta, L0);
  const int64_t n = bt.n, m = bt.m;
  bt.check(u.element_count(), 2 * n); bt.check(bi.element_count(), m);
  bt.check(bj.element_count(), m); bt.check(d0.element_count(), 2 * m);
  bt.check(ka.element_count(), m); bt.check(kb.element_count(), m);
  bt.check(energy->element_count(), m);
  if (!bt.ok) return ffi::Error::InvalidArgument("jaxdem beam kernel: inconsistent shapes");
  for (int64_t b = 0; b < bt.B; ++b) {
    Args<T> a{member<const T>(u, b, 2 * n), member<const T>(theta, b, n), nullptr,
              member<const int32_t>(bi, b, m), member<const int32_t>(bj, b, m),
              member<const T>(d0, b, 2 * m), member<const T>(L0, b, m),
              member<const T>(ka, b, m), member<const T>(kb, b, m), nullptr, T(0), T(0), T(0),
              false, n, m, 0, nullptr, nullptr, nullptr, nullptr};
    a.energy = member<T>(&*energy, b, m);
    run_pass(a);
  }
  return ffi::Error::Success();
}

}  // namespace

// intact, i, j, d0, L0, k_axial, k_bend, table: the bond arguments of both handlers
#define JAXDEM_BOND_ARGS(DT)                                                         \
  .Arg<ffi::Buffer<ffi::PRED>>().Arg<ffi::Buffer<ffi::S32>>().Arg<ffi::Buffer<ffi::S32>>() \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>()          \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<ffi::S32>>()

#define JAXDEM_BIND_FORCES(DT)                                               \
  ffi::Ffi::Bind()                                                           \
      .Arg<ffi::Buffer<DT>>() /* u */                                        \
      .Arg<ffi::Buffer<DT>>() /* theta */                                    \
      JAXDEM_BOND_ARGS(DT)                                                   \
      .Arg<ffi::Buffer<DT>>() /* scalars */                                  \
      .Attr<bool>("breaking")                                                \
      .Ret<ffi::Buffer<DT>>() /* f */                                        \
      .Ret<ffi::Buffer<DT>>() /* tau */                                      \
      .Ret<ffi::Buffer<ffi::PRED>>() /* intact */                            \
      .Ret<ffi::Buffer<DT>>() /* ends */

#define JAXDEM_BIND_STEP(DT)                                                 \
  ffi::Ffi::Bind()                                                           \
      .Arg<ffi::Buffer<DT>>() /* u */                                        \
      .Arg<ffi::Buffer<DT>>() /* theta */                                    \
      .Arg<ffi::Buffer<DT>>() /* v */                                        \
      .Arg<ffi::Buffer<DT>>() /* omega */                                    \
      .Arg<ffi::Buffer<DT>>() /* f */                                        \
      .Arg<ffi::Buffer<DT>>() /* tau */                                      \
      JAXDEM_BOND_ARGS(DT)                                                   \
      .Arg<ffi::Buffer<DT>>() /* inv_m */                                    \
      .Arg<ffi::Buffer<DT>>() /* inv_J */                                    \
      .Arg<ffi::Buffer<ffi::PRED>>() /* fixed */                             \
      .Arg<ffi::Buffer<ffi::PRED>>() /* moving */                            \
      .Arg<ffi::Buffer<DT>>() /* scalars */                                  \
      .Attr<bool>("breaking")                                                \
      .Attr<int64_t>("axis")                                                 \
      .Ret<ffi::Buffer<DT>>().Ret<ffi::Buffer<DT>>() /* u, theta */          \
      .Ret<ffi::Buffer<DT>>().Ret<ffi::Buffer<DT>>() /* v, omega */          \
      .Ret<ffi::Buffer<DT>>().Ret<ffi::Buffer<DT>>() /* f, tau */            \
      .Ret<ffi::Buffer<ffi::PRED>>() /* intact */                            \
      .Ret<ffi::Buffer<DT>>() /* ends */

XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_beam_forces_f64, Forces<ffi::F64>, JAXDEM_BIND_FORCES(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_beam_forces_f32, Forces<ffi::F32>, JAXDEM_BIND_FORCES(ffi::F32));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_verlet_step_f64, Step<ffi::F64>, JAXDEM_BIND_STEP(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_verlet_step_f32, Step<ffi::F32>, JAXDEM_BIND_STEP(ffi::F32));

#define JAXDEM_BIND_ENERGY(DT)                                                          \
  ffi::Ffi::Bind()                                                                      \
      .Arg<ffi::Buffer<DT>>() /* u */                                                   \
      .Arg<ffi::Buffer<DT>>() /* theta */                                               \
      .Arg<ffi::Buffer<ffi::S32>>().Arg<ffi::Buffer<ffi::S32>>() /* i, j */             \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>() /* d0, L0 */                       \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>() /* k_axial, k_bend */              \
      .Ret<ffi::Buffer<DT>>() /* U per bond */

XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_bond_energy_f64, Energy<ffi::F64>, JAXDEM_BIND_ENERGY(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_bond_energy_f32, Energy<ffi::F32>, JAXDEM_BIND_ENERGY(ffi::F32));

// Seconds spent in the force pass and the number of passes since the last reset.
extern "C" void jaxdem_kernel_stats(double* seconds, int64_t* calls, int reset) {
  *seconds = 1e-9 * static_cast<double>(g_ns.load());
  *calls = g_calls.load();
  if (reset) {
    g_ns.store(0);
    g_calls.store(0);
  }
}
