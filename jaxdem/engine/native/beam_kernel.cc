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
// The 3D step (jaxdem.dims.three: quaternions, corotated frame, torsion) is the second
// half of this file: same phases and pool, its law on explicit vector lanes.
//
// Built at first use by jaxdem/engine/native/__init__.py (g++ -O3 -march=native).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <thread>
#include <type_traits>
#include <utility>
#if defined(__AVX__)
#include <immintrin.h>
#endif

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

// the law's helpers must inline into the vectorised bond loop (a call keeps its locals in memory)
#define JAXDEM_INLINE inline __attribute__((always_inline))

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
JAXDEM_INLINE T atan2_poly(T y, T x) {  // jaxdem.dims.two.atan2, branch-free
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
  using Real = T;
  static constexpr int kEnd = 3;  // values per bond end in `ends`
  static constexpr int kPad = 2 * kEnd, kPadLen = kEnd;  // the zero row 2M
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
  const T* sscale = nullptr;  // per-bond strength factor s_b (M,), null: all ones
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

template <typename T, bool BREAK, bool SCALED>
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
    const T* __restrict ss = a.sscale + (SCALED ? b0 : 0);
    for (int64_t k = 0; k < nb; ++k) {
      Mask ok = intact[k];  // an integer as wide as T, so that the loop vectorises
      if constexpr (BREAK) {  // max(σ_eq, 0) <= s_b σ_B^f; a NaN σ_eq breaks it, as in JAX
        const T limit = SCALED ? strength * ss[k] : strength;
        const T sig = osig[k] < T(0) ? T(0) : osig[k];  // max(σ, 0), keeping a NaN
        ok = ok & static_cast<Mask>(sig <= limit);
      }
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
  else if (!a.breaking) bonds_impl<T, false, false>(a, lo, hi);
  else if (a.sscale) bonds_impl<T, true, true>(a, lo, hi);
  else bonds_impl<T, true, false>(a, lo, hi);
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

// ---------------------------------------------------------------------------------------
// 3D (jaxdem.dims.three; docs/model.md §3, "3D"): DEs carry u (N,3), a unit
// quaternion q (N,4) = (w, x, y, z) body→world, v, ω (N,3) world frame. Per bond the
// kinematics are evaluated in "delta" form (every small quantity without cancellation, so
// float32 keeps the signal of small motions): R = I + S, S = 2w[v]× + 2(vvᵀ − |v|²I);
// e − e0 = du/L − e0 ext/L; X_k = Cᵀ F_k − I = C0ᵀ δF_k + δCᵀ F_k (δF = S C0); θ_k =
// log(I + X_k) from vee(X − Xᵀ)/2 and cos φ = 1 + tr X/2. The loads are the exact
// gradient of U (reverse mode written out): with g_k = ∂U/∂θ_k (the generalised moments),
// an end frame's left perturbation δ = Cᵀ(φ_k − ψ) moves θ_k by J_l⁻¹(θ_k) δ, and ψ, the
// infinitesimal rotation of the corotated frame C, has components ψ_a = −b·δd/L,
// ψ_b = a·δd/L, ψ_e = (½ φ_i·(f_i × b) + ½ φ_j·(f_j × b) − (ā·e)(b·δd)/L)/|a_raw|
// (f_k = F_k a0). So with h_k = J_l⁻ᵀ g_k = g + ½ θ×g + β θ×(θ×g), H = h_i + h_j:
//   ∂U/∂d   = N e + (H_e (ā·e)/|a_raw| + H_a) b/L − H_b a/L   (force on i; on j its negative)
//   ∂U/∂φ_k = C h_k − (H_e / (2|a_raw|)) f_k × b              (moment on k: its negative)
// β = 1/φ² − (1 + cos φ)/(2φ sin φ) (its series below φ² = 0.1).
// A group of W bonds whose end rotations are all small (sin² φ < 1e-2, cos φ > 0) takes
// series for φ/sin φ = asin(s)/s and β, and one for 1 − 1/|a_raw| where |a_raw|² − 1 <
// 1e-3 in every lane: no root, arctangent or division there, the same loads to round-off
// (the law was latency-bound on its divisions and roots; bench/law_mca.py).

template <typename T>
struct Args3 {
  using Real = T;
  // `ends` (2M + 1 rows of 6) holds one record a bond, [f_i, m_i, m_j] (9; f_j = −f_i,
  // 25 % less to write and read than a row per end), and a zero record M: table entry e
  // reads bond e's i end, bond e − M's j end, or (2M) the zeros.
  static constexpr int kPad = 9, kPadLen = 9;
  const T* u = nullptr;      // (N, 3)
  const T* q = nullptr;      // (N, 4)
  const bool* intact = nullptr;
  const int32_t* bi = nullptr;
  const int32_t* bj = nullptr;
  const T* d0 = nullptr;     // (M, 3)
  const T* L0 = nullptr;
  const T* ka = nullptr;     // E A / L0
  const T* kt = nullptr;     // G J_t / L0
  const T* kb = nullptr;     // 2 E I / L0
  const T* frame = nullptr;  // (M, 3, 3): C0 = [e0, a0, b0] as columns
  const T* sscale = nullptr; // (M,) strength factor, null: ones
  const int32_t* table = nullptr;
  T inv_A = 0, rb_I = 0, strength = 0, rb_Jt = 0;
  bool breaking = false;
  int64_t n = 0, m = 0, k = 0;
  T* f = nullptr;    // (N, 3)
  T* tau = nullptr;  // (N, 3)
  bool* intact_out = nullptr;
  T* ends = nullptr;  // (2M + 1, 6)
  const T *u0 = nullptr, *q0 = nullptr, *v0 = nullptr, *w0 = nullptr, *f0 = nullptr,
          *tau0 = nullptr, *inv_m = nullptr, *inv_J = nullptr;
  const bool *fixed = nullptr, *moving = nullptr;
  int64_t axis = 0;
  T dt = 0, U = 0, V = 0;
  T *u_out = nullptr, *q_out = nullptr, *v_out = nullptr, *w_out = nullptr;
  T* energy = nullptr;
};

// half kick, drift and the orientation's drift q ← normalise(exp(Δt ω½) ⊗ q)
// (jaxdem.dims.three.quat_exp / drift_rotation: below |Δt ω½|² = 1e-12 the same series;
// up to 1e-2 the Taylor series of cos and sin to round-off, beyond that libm).
template <typename T>
void drift_scalar(const Args3<T>& a, int64_t lo, int64_t hi) {
  const T h = T(0.5) * a.dt;
  for (int64_t p = lo; p < hi; ++p) {
    T vh[3], wh[3];
    #pragma GCC unroll 16
    for (int c = 0; c < 3; ++c) {
      vh[c] = a.v0[3 * p + c] + h * a.f0[3 * p + c] * a.inv_m[p];
      wh[c] = a.w0[3 * p + c] + h * a.tau0[3 * p + c] * a.inv_J[p];
      a.v_out[3 * p + c] = vh[c];
      a.w_out[3 * p + c] = wh[c];
    }
    const T pu = a.moving[p] ? a.U : T(0);
    #pragma GCC unroll 16
    for (int c = 0; c < 3; ++c) {
      const T x = a.u0[3 * p + c] + a.dt * vh[c];
      a.u_out[3 * p + c] = (a.fixed[p] && a.axis == c) ? pu : x;
    }
    const T rx = a.dt * wh[0], ry = a.dt * wh[1], rz = a.dt * wh[2];
    const T t2 = rx * rx + ry * ry + rz * rz;
    T pw, half;
    if (t2 < T(1e-12)) {
      half = T(0.5) - t2 / T(48);
      pw = T(1) - t2 / T(8);
    } else if (t2 < T(1e-2)) {  // x = t/2: cos x, ½ sin(x)/x by Taylor (next term < 1e-20)
      const T x2 = T(0.25) * t2;
      pw = T(1) + x2 * (T(-1.0 / 2) + x2 * (T(1.0 / 24) + x2 * (T(-1.0 / 720) + x2 * (T(1.0 / 40320)))));
      half = T(0.5) * (T(1) + x2 * (T(-1.0 / 6) + x2 * (T(1.0 / 120) + x2 * (T(-1.0 / 5040) + x2 * (T(1.0 / 362880))))));
    } else {
      const T t = std::sqrt(t2);
      half = std::sin(T(0.5) * t) / t;
      pw = std::cos(T(0.5) * t);
    }
    const T px = half * rx, py = half * ry, pz = half * rz;
    const T* q = a.q0 + 4 * p;
    const T qw = q[0], qx = q[1], qy = q[2], qz = q[3];
    const T nw = pw * qw - px * qx - py * qy - pz * qz;
    const T nx = pw * qx + px * qw + py * qz - pz * qy;
    const T ny = pw * qy - px * qz + py * qw + pz * qx;
    const T nz = pw * qz + px * qy - py * qx + pz * qw;
    const T inv = T(1) / std::sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
    T* o = a.q_out + 4 * p;
    o[0] = nw * inv; o[1] = nx * inv; o[2] = ny * inv; o[3] = nz * inv;
  }
}

// The 3D law is written once for T = a float (the energy pass, the drift) or a GCC vector
// of floats (the bond pass: W bonds per operation, W = 8 doubles or 16 floats with
// AVX-512, 4 or 8 with AVX). GCC's auto-vectoriser gave up on this loop (its ≈ 600
// operations on local arrays), so the lanes are explicit; every lane does exactly the
// scalar arithmetic, so the width changes the speed, never the numbers. AVX-512 over
// AVX2: single-thread CPU time per bond-step −10 to −17 % (f64), −10 % (f32) on this
// VM's Xeon (bench/step.py --dim 3, JAXDEM_NATIVE_THREADS=1).
#if defined(__AVX512F__)
typedef double VecD __attribute__((vector_size(64)));
typedef float VecF __attribute__((vector_size(64)));
JAXDEM_INLINE VecD vsqrt(VecD x) { return (VecD)_mm512_sqrt_pd((__m512d)x); }
JAXDEM_INLINE VecF vsqrt(VecF x) { return (VecF)_mm512_sqrt_ps((__m512)x); }
template <typename T> struct Lanes;
template <> struct Lanes<double> { using V = VecD; };
template <> struct Lanes<float> { using V = VecF; };
#elif defined(__AVX__)
typedef double VecD __attribute__((vector_size(32)));
typedef float VecF __attribute__((vector_size(32)));
JAXDEM_INLINE VecD vsqrt(VecD x) { return (VecD)_mm256_sqrt_pd((__m256d)x); }
JAXDEM_INLINE VecF vsqrt(VecF x) { return (VecF)_mm256_sqrt_ps((__m256)x); }
template <typename T> struct Lanes;
template <> struct Lanes<double> { using V = VecD; };
template <> struct Lanes<float> { using V = VecF; };
#else
template <typename T> struct Lanes { using V = T; };  // one bond at a time
#endif
JAXDEM_INLINE double vsqrt(double x) { return std::sqrt(x); }
JAXDEM_INLINE float vsqrt(float x) { return std::sqrt(x); }

template <typename T> struct Elem { using type = std::remove_reference_t<decltype(std::declval<T&>()[0])>; };
template <> struct Elem<double> { using type = double; };
template <> struct Elem<float> { using type = float; };
template <typename T>
JAXDEM_INLINE T cst(double x) { return T{} + static_cast<typename Elem<T>::type>(x); }
template <typename T>
JAXDEM_INLINE T vabs(T x) { return x < cst<T>(0) ? -x : x; }

// atan2(y, x) for y >= +0: jaxdem.dims.two.atan2 (same reduction and polynomial)
template <typename T>
JAXDEM_INLINE T atan2_nonneg(T y, T x) {
  const T ax = vabs(x);
  const auto steep = y > ax;
  const T num = steep ? -x : y;
  const T den = steep ? y : x;
  const auto big = vabs(num) > cst<T>(kTanPi8) * vabs(den);
  const T s = ((num < cst<T>(0)) == (den < cst<T>(0))) ? cst<T>(1) : cst<T>(-1);
  const T z = (big ? num - s * den : num) /
              (big ? den + s * num : (den == cst<T>(0) ? cst<T>(1) : den));
  const T w = z * z;
  T p = cst<T>(kAtan[10]);
#pragma GCC unroll 16
  for (int k = 9; k >= 0; --k) p = p * w + cst<T>(kAtan[k]);
  const T base = steep ? cst<T>(kPi / 2) : (x < cst<T>(0) ? cst<T>(kPi) : cst<T>(0));
  return (base + (big ? s * cst<T>(kPi / 4) : cst<T>(0))) + z * p;
}

// series coefficients of β(φ) = 1/φ² − (1 + cos φ)/(2 φ sin φ) = Σ β_k φ^(2k)
constexpr double kBeta[6] = {1.0 / 12, 1.0 / 720, 1.0 / 30240, 1.0 / 1209600, 1.0 / 47900160,
                             1.0 / 1892437580.3183};

// S' = C0ᵀ S C0 of one end (9, row-major), R(q) = I + S: the quaternion's vector part
// turned into the bond frame, v' = C0ᵀ v, then S' = 2w[v']× + 2(v'v'ᵀ − |v'|²I) (small for
// a small rotation: no 1 − 2(y² + z²) cancellation). C0 row-major [r][c], column c = e0, a0, b0.
template <typename T>
JAXDEM_INLINE void delta_frame_local(T w, T x, T y, T z, const T* C0, T* Sl) {
  const T two = cst<T>(2);
  T v[3];
#pragma GCC unroll 16
  for (int c = 0; c < 3; ++c) v[c] = C0[c] * x + C0[3 + c] * y + C0[6 + c] * z;
  const T vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  const T tw = two * w;
#pragma GCC unroll 16
  for (int r = 0; r < 3; ++r)
#pragma GCC unroll 16
    for (int c = 0; c < 3; ++c) Sl[3 * r + c] = two * v[r] * v[c] - (r == c ? two * vv : cst<T>(0));
  Sl[1] -= tw * v[2]; Sl[2] += tw * v[1]; Sl[3] += tw * v[2];
  Sl[5] -= tw * v[0]; Sl[6] -= tw * v[1]; Sl[7] += tw * v[0];
}

// X = Cᵀ F − I = Y + S' + Y S' of one end (Y = δCᵀ C0, shared by both ends; the same
// matrix as C0ᵀ δF + δCᵀ F, one 3×3 product instead of two): its axial vector w = sin φ n
// and c = cos φ = 1 + tr X / 2
template <typename T>
JAXDEM_INLINE void end_axial(const T* Y, const T* Sl, T* w, T& s2, T& c) {
  T X[9];
#pragma GCC unroll 16
  for (int r = 0; r < 3; ++r)
#pragma GCC unroll 16
    for (int k = 0; k < 3; ++k)
      X[3 * r + k] = Y[3 * r + k] + Sl[3 * r + k] + Y[3 * r] * Sl[k] + Y[3 * r + 1] * Sl[3 + k] +
                     Y[3 * r + 2] * Sl[6 + k];
  const T half = cst<T>(0.5);
  w[0] = half * (X[7] - X[5]); w[1] = half * (X[2] - X[6]); w[2] = half * (X[3] - X[1]);
  s2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
  c = cst<T>(1) + half * (X[0] + X[4] + X[8]);
}

// θ = log(I + X) = (φ / sin φ) w, any φ: φ = atan2(sin φ, cos φ), s = sin φ
template <typename T>
JAXDEM_INLINE void end_rotation(const T* w, T s2, T c, T* th, T& phi, T& s) {
  const auto small = (s2 < cst<T>(1e-12)) & (c > cst<T>(0));
  s = vsqrt(s2);
  phi = atan2_nonneg(s, c);
  const T exact = phi / (s > cst<T>(0) ? s : cst<T>(1)), series = cst<T>(1) + s2 * cst<T>(1.0 / 6);
  const T ratio = small ? series : exact;
  th[0] = ratio * w[0]; th[1] = ratio * w[1]; th[2] = ratio * w[2];
}

// asin(s)/s = Σ a_k s^(2k): on s² < 1e-2 the terms past a_7 are below 1.2e-18
constexpr double kAsin[8] = {1.0, 1.0 / 6, 3.0 / 40, 5.0 / 112, 35.0 / 1152, 63.0 / 2816,
                             231.0 / 13312, 143.0 / 10240};
constexpr double kSmallRot = 1e-2;  // sin² φ below which (and cos φ > 0) the series serve

// θ for sin² φ < kSmallRot and cos φ > 0 (φ < 0.1002): φ / sin φ = asin(s)/s by its series,
// no root, arctangent or division; p2 = φ²
template <typename T>
JAXDEM_INLINE void end_rotation_small(const T* w, T s2, T* th, T& p2) {
  T r = cst<T>(kAsin[7]);
#pragma GCC unroll 16
  for (int k = 6; k >= 0; --k) r = r * s2 + cst<T>(kAsin[k]);
  th[0] = r * w[0]; th[1] = r * w[1]; th[2] = r * w[2];
  p2 = (r * r) * s2;
}

// h = J_l⁻ᵀ(θ) g = g + ½ θ×g + β θ×(θ×g)
template <typename T>
JAXDEM_INLINE void log_adjoint(const T* th, T phi, T s, T c, const T* g, T* h) {
  const T p2 = phi * phi;
  T ser = cst<T>(kBeta[5]);
#pragma GCC unroll 16
  for (int k = 4; k >= 0; --k) ser = ser * p2 + cst<T>(kBeta[k]);
  const auto use_ser = p2 < cst<T>(0.1);
  const T p2s = use_ser ? cst<T>(1) : p2, ps = use_ser ? cst<T>(1) : phi * s;
  const T closed = cst<T>(1) / p2s - (cst<T>(1) + c) / (cst<T>(2) * ps);
  const T beta = use_ser ? ser : closed;
  const T tg[3] = {th[1] * g[2] - th[2] * g[1], th[2] * g[0] - th[0] * g[2], th[0] * g[1] - th[1] * g[0]};
  const T ttg[3] = {th[1] * tg[2] - th[2] * tg[1], th[2] * tg[0] - th[0] * tg[2], th[0] * tg[1] - th[1] * tg[0]};
#pragma GCC unroll 16
  for (int k = 0; k < 3; ++k) h[k] = g[k] + cst<T>(0.5) * tg[k] + beta * ttg[k];
}

// the same for φ² < 0.0101 (end_rotation_small): β by its series alone
template <typename T>
JAXDEM_INLINE void log_adjoint_small(const T* th, T p2, const T* g, T* h) {
  T beta = cst<T>(kBeta[5]);
#pragma GCC unroll 16
  for (int k = 4; k >= 0; --k) beta = beta * p2 + cst<T>(kBeta[k]);
  const T tg[3] = {th[1] * g[2] - th[2] * g[1], th[2] * g[0] - th[0] * g[2], th[0] * g[1] - th[1] * g[0]};
  const T ttg[3] = {th[1] * tg[2] - th[2] * tg[1], th[2] * tg[0] - th[0] * tg[2], th[0] * tg[1] - th[1] * tg[0]};
#pragma GCC unroll 16
  for (int k = 0; k < 3; ++k) h[k] = g[k] + cst<T>(0.5) * tg[k] + beta * ttg[k];
}

template <typename T>
JAXDEM_INLINE T dot3(const T* a, const T* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
template <typename T>
JAXDEM_INLINE void cross3(const T* a, const T* b, T* o) {
  o[0] = a[1] * b[2] - a[2] * b[1]; o[1] = a[2] * b[0] - a[0] * b[2]; o[2] = a[0] * b[1] - a[1] * b[0];
}

// Kinematics of one bond, its vectors in the bond frame: ext, 1/L, e, a, b, the end frames'
// a-columns, ā·e, 1/|a_raw|, θ_i, θ_j (with φ, sin, cos of each).
template <typename T>
struct Kin3 {
  T ext, inv_L, e[3], a[3], b[3], Fai[3], Faj[3], ae, inv_n;  // Fa: the end frames' a-columns
  T wi[3], wj[3], s2i, s2j, ci, cj;  // X's axial vectors, sin² φ and cos φ of each end
  T ti[3], tj[3], pi, si, pj, sj;      // θ_i, θ_j; φ and sin φ (small: φ², unused)
};

JAXDEM_INLINE bool all_lanes(bool m) { return m; }
template <typename M>
JAXDEM_INLINE bool all_lanes(M m) {  // a group-wide branch: every lane's condition holds
#ifdef JAXDEM_MCA_SERIES  // bench/law_mca.py (assembly to analyse, never run): 1 the series, 0 the exact law
  return JAXDEM_MCA_SERIES;
#endif
#if defined(__AVX__)
  if constexpr (sizeof(M) == 32) {  // one movemask (GCC extracted and tested each lane)
    if constexpr (sizeof(m[0]) == 8) return _mm256_movemask_pd((__m256d)m) == 0xF;
    else return _mm256_movemask_ps((__m256)m) == 0xFF;
  }
#endif
  constexpr int W = sizeof(M) / sizeof(m[0]);
  auto r = m[0];
#pragma GCC unroll 16
  for (int k = 1; k < W; ++k) r &= m[k];
  return r != 0;
}

// 1 − 1/√(1 + x) = Σ b_k x^k (k ≥ 1): on |x| < 1e-3 the terms past b_6 are below 4.3e-19 of it
constexpr double kShrink[6] = {1.0 / 2, -3.0 / 8, 5.0 / 16, -35.0 / 128, 63.0 / 256, -231.0 / 1024};
constexpr double kSmallShrink = 1e-3;

template <typename T>
JAXDEM_INLINE void kinematics3(const T* du_w, const T* qi, const T* qj, T L0, const T* C0,
                               Kin3<T>& K) {
  // All in the bond frame, where C0 = I, e0, a0, b0 are the unit axes and d0 = (L0, 0, 0):
  // du and the loads are turned once (C0ᵀ du here, C0 x for the loads by to_world), and
  // every product with C0 inside the law drops out (Y = δCᵀ C0 is δC's columns as rows).
  const T one = cst<T>(1), two = cst<T>(2), half = cst<T>(0.5);
  T du[3];
#pragma GCC unroll 16
  for (int c = 0; c < 3; ++c) du[c] = C0[c] * du_w[0] + C0[3 + c] * du_w[1] + C0[6 + c] * du_w[2];
  const T d[3] = {L0 + du[0], du[1], du[2]};
  const T L = vsqrt(dot3(d, d));
  const T Sm = L + L0;
  const T q = one / (L * Sm);
  K.ext = (two * L0 * du[0] + dot3(du, du)) * (L * q);
  K.inv_L = Sm * q;
  const T de[3] = {(du[0] - K.ext) * K.inv_L, du[1] * K.inv_L, du[2] * K.inv_L};
  K.e[0] = one + de[0]; K.e[1] = de[1]; K.e[2] = de[2];
  T Si[9], Sj[9];
  delta_frame_local(qi[0], qi[1], qi[2], qi[3], C0, Si);
  delta_frame_local(qj[0], qj[1], qj[2], qj[3], C0, Sj);
  // S' a-columns: the a-columns of δF_i, δF_j
  const T sai[3] = {Si[1], Si[4], Si[7]}, saj[3] = {Sj[1], Sj[4], Sj[7]};
  T dab[3], dr[3];
#pragma GCC unroll 16
  for (int k = 0; k < 3; ++k) dab[k] = half * (sai[k] + saj[k]);
  K.Fai[0] = sai[0]; K.Fai[1] = one + sai[1]; K.Fai[2] = sai[2];
  K.Faj[0] = saj[0]; K.Faj[1] = one + saj[1]; K.Faj[2] = saj[2];
  K.ae = de[1] + dot3(dab, K.e);
#pragma GCC unroll 16
  for (int k = 0; k < 3; ++k) dr[k] = dab[k] - K.ae * K.e[k];
  const T mm = two * dr[1] + dot3(dr, dr);  // |a_raw|² − 1
  T shrink;  // 1 − 1/|a_raw|
  if (all_lanes(vabs(mm) < cst<T>(kSmallShrink))) {  // the series: no root, no division
    T p = cst<T>(kShrink[5]);
#pragma GCC unroll 16
    for (int k = 4; k >= 0; --k) p = p * mm + cst<T>(kShrink[k]);
    shrink = mm * p;
    K.inv_n = one - shrink;
  } else {
    const T nn = vsqrt(one + mm);
    K.inv_n = one / nn;
    shrink = mm * K.inv_n / (one + nn);
  }
  const T da[3] = {dr[0] * K.inv_n, dr[1] * K.inv_n - shrink, dr[2] * K.inv_n};
  K.a[0] = da[0]; K.a[1] = one + da[1]; K.a[2] = da[2];
  T t1[3];
  cross3(de, K.a, t1);
  const T db[3] = {t1[0], t1[1] - da[2], t1[2] + da[1]};  // δe × a + e0 × δa
  K.b[0] = db[0]; K.b[1] = db[1]; K.b[2] = one + db[2];
  const T Y[9] = {de[0], de[1], de[2], da[0], da[1], da[2], db[0], db[1], db[2]};
  end_axial(Y, Si, K.wi, K.s2i, K.ci);
  end_axial(Y, Sj, K.wj, K.s2j, K.cj);
}

// whether both ends of every lane are small rotations (end_rotation_small)
template <typename T>
JAXDEM_INLINE bool small_rotations(const Kin3<T>& K) {
  const T lim = cst<T>(kSmallRot), zero = cst<T>(0);
  return all_lanes((K.s2i < lim) & (K.ci > zero) & (K.s2j < lim) & (K.cj > zero));
}

template <bool SMALL, typename T>
JAXDEM_INLINE void end_rotations(Kin3<T>& K) {
  if constexpr (SMALL) {
    end_rotation_small(K.wi, K.s2i, K.ti, K.pi);
    end_rotation_small(K.wj, K.s2j, K.tj, K.pj);
  } else {
    end_rotation(K.wi, K.s2i, K.ci, K.ti, K.pi, K.si);
    end_rotation(K.wj, K.s2j, K.cj, K.tj, K.pj, K.sj);
  }
}

// x ← C0 x: a bond-frame vector in the world frame
template <typename T>
JAXDEM_INLINE void to_world(const T* C0, T* x) {
  const T y[3] = {x[0], x[1], x[2]};
#pragma GCC unroll 16
  for (int r = 0; r < 3; ++r) x[r] = C0[3 * r] * y[0] + C0[3 * r + 1] * y[1] + C0[3 * r + 2] * y[2];
}

// Loads of one bond from its kinematics, in the bond frame (to_world turns them): force on
// i (on j: minus), moments on i and j,
// and the generalised N, T and max(|M_i|, |M_j|)² for the failure criterion.
template <bool SMALL, typename T>
JAXDEM_INLINE void loads3(const Kin3<T>& K, T ka, T kt, T kb, T* fi, T* mi, T* mj, T& N, T& Tq,
                          T& M2) {
  const T two = cst<T>(2);
  N = ka * K.ext;
  Tq = kt * (K.tj[0] - K.ti[0]);
  const T gi[3] = {-Tq, kb * (two * K.ti[1] + K.tj[1]), kb * (two * K.ti[2] + K.tj[2])};
  const T gj[3] = {Tq, kb * (K.ti[1] + two * K.tj[1]), kb * (K.ti[2] + two * K.tj[2])};
  const T Mi2 = gi[1] * gi[1] + gi[2] * gi[2], Mj2 = gj[1] * gj[1] + gj[2] * gj[2];
  M2 = Mi2 > Mj2 ? Mi2 : Mj2;  // max |M|² of the ends: √ is monotone and correctly rounded,
                               // so √M2 is max(|M_i|, |M_j|) bit for bit, with one root
  T hi[3], hj[3];
  if constexpr (SMALL) {
    log_adjoint_small(K.ti, K.pi, gi, hi);
    log_adjoint_small(K.tj, K.pj, gj, hj);
  } else {
    log_adjoint(K.ti, K.pi, K.si, K.ci, gi, hi);
    log_adjoint(K.tj, K.pj, K.sj, K.cj, gj, hj);
  }
  const T H0 = hi[0] + hj[0], H1 = hi[1] + hj[1], H2 = hi[2] + hj[2];
  const T cb = (H0 * K.ae * K.inv_n + H1) * K.inv_L, ca = H2 * K.inv_L;
#pragma GCC unroll 16
  for (int k = 0; k < 3; ++k) fi[k] = N * K.e[k] + cb * K.b[k] - ca * K.a[k];
  const T kk = cst<T>(0.5) * H0 * K.inv_n;
  T xi[3], xj[3];
  cross3(K.Fai, K.b, xi);
  cross3(K.Faj, K.b, xj);
#pragma GCC unroll 16
  for (int k = 0; k < 3; ++k) {
    mi[k] = kk * xi[k] - (K.e[k] * hi[0] + K.a[k] * hi[1] + K.b[k] * hi[2]);
    mj[k] = kk * xj[k] - (K.e[k] * hj[0] + K.a[k] * hj[1] + K.b[k] * hj[2]);
  }
}

// Bonds W at a time (W lanes): load the group's DE data and constants into lanes, run the
// law, write the masked records (one a bond: [f_i, m_i, m_j], f_j = −f_i; the DE pass
// picks the end and the sign).
enum { kDu = 0, kQi = 3, kQj = 7, kL0 = 11, kC0 = 12, kKa = 21, kKt = 22, kKb = 23, kCols = 24 };

template <typename V>
struct Group3 {
  V du[3], qi[4], qj[4], L0, C0[9], ka, kt, kb;
};

// bonds b .. b + W − 1 (the last valid one repeated past nvalid) into lanes: scalar loads
// into columns. Not auto-vectorised: GCC's gather version was slower (−30 % CPU time
// without it, AMD EPYC, AVX2).
template <typename T, typename V>
JAXDEM_INLINE void load_group_scalar(const Args3<T>& a, int64_t b, int64_t nvalid, Group3<V>& G) {
  constexpr int64_t W = sizeof(V) / sizeof(T);
  alignas(64) T t[kCols][W];
  for (int64_t k = 0; k < W; ++k) {
    const int64_t e = b + std::min(k, nvalid - 1);
    const int64_t i = a.bi[e], j = a.bj[e];
    for (int c = 0; c < 3; ++c) t[kDu + c][k] = a.u[3 * j + c] - a.u[3 * i + c];
    for (int c = 0; c < 4; ++c) {
      t[kQi + c][k] = a.q[4 * i + c];
      t[kQj + c][k] = a.q[4 * j + c];
    }
    t[kL0][k] = a.L0[e];
    for (int c = 0; c < 9; ++c) t[kC0 + c][k] = a.frame[9 * e + c];
    t[kKa][k] = a.ka[e]; t[kKt][k] = a.kt[e]; t[kKb][k] = a.kb[e];
  }
  auto col = [&](int c) { return *reinterpret_cast<const V*>(&t[c][0]); };
  for (int c = 0; c < 3; ++c) G.du[c] = col(kDu + c);
  for (int c = 0; c < 4; ++c) { G.qi[c] = col(kQi + c); G.qj[c] = col(kQj + c); }
  for (int c = 0; c < 9; ++c) G.C0[c] = col(kC0 + c);
  G.L0 = col(kL0); G.ka = col(kKa); G.kt = col(kKt); G.kb = col(kKb);
}

template <typename T, typename V>
__attribute__((noinline, optimize("no-tree-vectorize")))
void load_group_slow(const Args3<T>& a, int64_t b, int64_t nvalid, Group3<V>& G) {
  load_group_scalar<T, V>(a, b, nvalid, G);
}

#if defined(__AVX2__) && !defined(__AVX512F__)
// AVX2, 4 doubles: the DE data and the bond constants as rows of 4 bonds, transposed in
// registers (loads of whole rows instead of a scalar load and store per value).
// rows r0..r3 (4 bonds × 4 doubles) → columns c0..c3
JAXDEM_INLINE void tr4(__m256d r0, __m256d r1, __m256d r2, __m256d r3, VecD* c) {
  const __m256d t0 = _mm256_unpacklo_pd(r0, r1), t1 = _mm256_unpackhi_pd(r0, r1);
  const __m256d t2 = _mm256_unpacklo_pd(r2, r3), t3 = _mm256_unpackhi_pd(r2, r3);
  c[0] = (VecD)_mm256_permute2f128_pd(t0, t2, 0x20);
  c[1] = (VecD)_mm256_permute2f128_pd(t1, t3, 0x20);
  c[2] = (VecD)_mm256_permute2f128_pd(t0, t2, 0x31);
  c[3] = (VecD)_mm256_permute2f128_pd(t1, t3, 0x31);
}
JAXDEM_INLINE void load_group(const Args3<double>& a, int64_t b, int64_t nvalid, Group3<VecD>& G) {
  if (nvalid < 4) return load_group_slow<double, VecD>(a, b, nvalid, G);
  const __m256i m3 = _mm256_set_epi64x(0, -1, -1, -1);
  const int64_t i0 = a.bi[b], i1 = a.bi[b + 1], i2 = a.bi[b + 2], i3 = a.bi[b + 3];
  const int64_t j0 = a.bj[b], j1 = a.bj[b + 1], j2 = a.bj[b + 2], j3 = a.bj[b + 3];
  const double* u = a.u;
  VecD c[4];
  // rows of 3 loaded as 4 (the 4th lane unused): masked loads only where a row is the
  // last DE's (masked loads were slower on this AMD EPYC)
  if (std::max({i0, i1, i2, i3, j0, j1, j2, j3}) + 1 < a.n) {
    auto du = [&](int64_t i, int64_t j) { return _mm256_sub_pd(_mm256_loadu_pd(u + 3 * j), _mm256_loadu_pd(u + 3 * i)); };
    tr4(du(i0, j0), du(i1, j1), du(i2, j2), du(i3, j3), c);
  } else {
    auto du = [&](int64_t i, int64_t j) {
      return _mm256_sub_pd(_mm256_maskload_pd(u + 3 * j, m3), _mm256_maskload_pd(u + 3 * i, m3));
    };
    tr4(du(i0, j0), du(i1, j1), du(i2, j2), du(i3, j3), c);
  }
  G.du[0] = c[0]; G.du[1] = c[1]; G.du[2] = c[2];
  const double* q = a.q;
  tr4(_mm256_loadu_pd(q + 4 * i0), _mm256_loadu_pd(q + 4 * i1), _mm256_loadu_pd(q + 4 * i2),
      _mm256_loadu_pd(q + 4 * i3), G.qi);
  tr4(_mm256_loadu_pd(q + 4 * j0), _mm256_loadu_pd(q + 4 * j1), _mm256_loadu_pd(q + 4 * j2),
      _mm256_loadu_pd(q + 4 * j3), G.qj);
  const double* F = a.frame + 9 * b;
  tr4(_mm256_loadu_pd(F), _mm256_loadu_pd(F + 9), _mm256_loadu_pd(F + 18), _mm256_loadu_pd(F + 27), G.C0);
  tr4(_mm256_loadu_pd(F + 4), _mm256_loadu_pd(F + 13), _mm256_loadu_pd(F + 22), _mm256_loadu_pd(F + 31), G.C0 + 4);
  G.C0[8] = (VecD)_mm256_set_pd(F[35], F[26], F[17], F[8]);
  G.L0 = (VecD)_mm256_loadu_pd(a.L0 + b);
  G.ka = (VecD)_mm256_loadu_pd(a.ka + b);
  G.kt = (VecD)_mm256_loadu_pd(a.kt + b);
  G.kb = (VecD)_mm256_loadu_pd(a.kb + b);
}
// AVX2, 8 floats: rows of 4 floats, bond k in the low half and bond k + 4 in the high half
// of r_k, transposed within the halves → columns c0..c3 over bonds 0..7
JAXDEM_INLINE void tr4x2(__m256 r0, __m256 r1, __m256 r2, __m256 r3, VecF* c) {
  const __m256 t0 = _mm256_unpacklo_ps(r0, r1), t1 = _mm256_unpackhi_ps(r0, r1);
  const __m256 t2 = _mm256_unpacklo_ps(r2, r3), t3 = _mm256_unpackhi_ps(r2, r3);
  c[0] = (VecF)_mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0));
  c[1] = (VecF)_mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  c[2] = (VecF)_mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0));
  c[3] = (VecF)_mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
}
JAXDEM_INLINE void load_group(const Args3<float>& a, int64_t b, int64_t nvalid, Group3<VecF>& G) {
  if (nvalid < 8) return load_group_slow<float, VecF>(a, b, nvalid, G);
  const __m128i m3 = _mm_set_epi32(0, -1, -1, -1);
  int64_t i[8], j[8];
  for (int k = 0; k < 8; ++k) { i[k] = a.bi[b + k]; j[k] = a.bj[b + k]; }
  auto pair = [](__m128 lo, __m128 hi) { return _mm256_set_m128(hi, lo); };
  auto rows = [&](auto row, VecF* c) {
    tr4x2(pair(row(0), row(4)), pair(row(1), row(5)), pair(row(2), row(6)), pair(row(3), row(7)), c);
  };
  const float* u = a.u;
  const float* q = a.q;
  VecF c[4];
  int64_t top = 0;
  for (int k = 0; k < 8; ++k) top = std::max({top, i[k], j[k]});
  if (top + 1 < a.n)  // as for doubles: masked loads only for the last DE's row
    rows([&](int k) { return _mm_sub_ps(_mm_loadu_ps(u + 3 * j[k]), _mm_loadu_ps(u + 3 * i[k])); }, c);
  else
    rows([&](int k) { return _mm_sub_ps(_mm_maskload_ps(u + 3 * j[k], m3), _mm_maskload_ps(u + 3 * i[k], m3)); }, c);
  G.du[0] = c[0]; G.du[1] = c[1]; G.du[2] = c[2];
  rows([&](int k) { return _mm_loadu_ps(q + 4 * i[k]); }, G.qi);
  rows([&](int k) { return _mm_loadu_ps(q + 4 * j[k]); }, G.qj);
  const float* F = a.frame + 9 * b;
  rows([&](int k) { return _mm_loadu_ps(F + 9 * k); }, G.C0);
  rows([&](int k) { return _mm_loadu_ps(F + 9 * k + 4); }, G.C0 + 4);
  G.C0[8] = (VecF)_mm256_set_ps(F[71], F[62], F[53], F[44], F[35], F[26], F[17], F[8]);
  G.L0 = (VecF)_mm256_loadu_ps(a.L0 + b);
  G.ka = (VecF)_mm256_loadu_ps(a.ka + b);
  G.kt = (VecF)_mm256_loadu_ps(a.kt + b);
  G.kb = (VecF)_mm256_loadu_ps(a.kb + b);
}
#endif
template <typename T, typename V>
JAXDEM_INLINE void load_group(const Args3<T>& a, int64_t b, int64_t nvalid, Group3<V>& G) {
  load_group_slow<T, V>(a, b, nvalid, G);
}
template <typename V>
JAXDEM_INLINE auto lane(const V& x, int64_t k) { return x[k]; }
JAXDEM_INLINE double lane(double x, int64_t) { return x; }  // one bond at a time (no AVX)
JAXDEM_INLINE float lane(float x, int64_t) { return x; }

// Masked end loads of bonds b .. b + nvalid − 1 (at most W) from the law's lanes: ok =
// intact and σ_eq <= s_b σ_B^f (a NaN σ_eq breaks the bond, as in JAX).
template <typename T, bool BREAK, bool SCALED, typename V>
JAXDEM_INLINE void store_group_scalar(const Args3<T>& a, int64_t b, int64_t nvalid, const V* fi,
                                      const V* mi, const V* mj, V seq) {
  constexpr int64_t W = sizeof(V) / sizeof(T);
  T* __restrict rec = a.ends + 9 * b;
  for (int64_t k = 0; k < std::min(W, nvalid); ++k) {
    bool ok = a.intact[b + k];
    if constexpr (BREAK) {
      const T limit = SCALED ? a.strength * a.sscale[b + k] : a.strength;
      ok = ok && (lane(seq, k) <= limit);
    }
    a.intact_out[b + k] = ok;
    for (int c = 0; c < 3; ++c) {
      rec[9 * k + c] = ok ? lane(fi[c], k) : T(0);
      rec[9 * k + 3 + c] = ok ? lane(mi[c], k) : T(0);
      rec[9 * k + 6 + c] = ok ? lane(mj[c], k) : T(0);
    }
  }
}

template <typename T, bool BREAK, bool SCALED, typename V>
JAXDEM_INLINE void store_group(const Args3<T>& a, int64_t b, int64_t nvalid, const V* fi,
                               const V* mi, const V* mj, V seq) {
  store_group_scalar<T, BREAK, SCALED>(a, b, nvalid, fi, mi, mj, seq);
}

#if defined(__AVX2__) && !defined(__AVX512F__)
// 4 bonds at once: the mask as lanes, the records transposed back to rows, vector stores
// (36 contiguous values). Streaming stores were slower on two threads (the DE pass then
// read from memory what was still in the cache).
JAXDEM_INLINE VecD lanes_of_bools(const bool* p) {  // 4 bools → all-ones / zero lanes
  int32_t b4;
  __builtin_memcpy(&b4, p, 4);
  return (VecD)_mm256_castsi256_pd(_mm256_cmpgt_epi64(_mm256_cvtepu8_epi64(_mm_cvtsi32_si128(b4)),
                                                      _mm256_setzero_si256()));
}
template <bool BREAK, bool SCALED>
JAXDEM_INLINE void store_group(const Args3<double>& a, int64_t b, int64_t nvalid,
                               const VecD* fi, const VecD* mi, const VecD* mj, VecD seq) {
  double* rec = a.ends + 9 * b;
  if (nvalid < 4)
    return store_group_scalar<double, BREAK, SCALED>(a, b, nvalid, fi, mi, mj, seq);
  __m256d ok = (__m256d)lanes_of_bools(a.intact + b);
  if constexpr (BREAK) {
    const __m256d limit = SCALED ? _mm256_mul_pd(_mm256_set1_pd(a.strength), _mm256_loadu_pd(a.sscale + b))
                                 : _mm256_set1_pd(a.strength);
    ok = _mm256_and_pd(ok, _mm256_cmp_pd((__m256d)seq, limit, _CMP_LE_OQ));
  }
  const int bits = _mm256_movemask_pd(ok);
  bool* out = a.intact_out + b;
  out[0] = bits & 1; out[1] = (bits >> 1) & 1; out[2] = (bits >> 2) & 1; out[3] = (bits >> 3) & 1;
  auto m = [&](VecD x) { return _mm256_and_pd((__m256d)x, ok); };
  VecD R[4], S[4];
  tr4(m(fi[0]), m(fi[1]), m(fi[2]), m(mi[0]), R);
  tr4(m(mi[1]), m(mi[2]), m(mj[0]), m(mj[1]), S);
  const __m256d t = m(mj[2]);
  for (int k = 0; k < 4; ++k) {
    _mm256_storeu_pd(rec + 9 * k, (__m256d)R[k]);
    _mm256_storeu_pd(rec + 9 * k + 4, (__m256d)S[k]);
    rec[9 * k + 8] = t[k];
  }
}
#endif
#if defined(__AVX2__) && !defined(__AVX512F__)
// rows of 3 doubles of 4 DEs (12 contiguous values) as columns x, y, z, and back; the
// last row is loaded and stored in two parts, so nothing past the 12 is touched
JAXDEM_INLINE __m256d last_row(const double* s) {  // [s0, s1, s2, 0], nothing past s2 read
  return _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(s)), _mm_load_sd(s + 2), 1);
}
JAXDEM_INLINE void load_rows3(const double* s, VecD* c) {
  VecD t[4];
  tr4(_mm256_loadu_pd(s), _mm256_loadu_pd(s + 3), _mm256_loadu_pd(s + 6), last_row(s + 9), t);
  c[0] = t[0]; c[1] = t[1]; c[2] = t[2];
}
JAXDEM_INLINE void store_rows(double* d, const VecD* r) {  // 4 rows [x, y, z, ·]
  _mm256_storeu_pd(d, (__m256d)r[0]);  // its 4th value is overwritten by the next row
  _mm256_storeu_pd(d + 3, (__m256d)r[1]);
  _mm256_storeu_pd(d + 6, (__m256d)r[2]);
  _mm_storeu_pd(d + 9, _mm256_castpd256_pd128((__m256d)r[3]));
  d[11] = r[3][2];
}
JAXDEM_INLINE void store_rows3(double* d, const VecD* c) {
  VecD r[4];
  tr4((__m256d)c[0], (__m256d)c[1], (__m256d)c[2], _mm256_setzero_pd(), r);
  store_rows(d, r);
}
JAXDEM_INLINE void load_rows(const double* s, VecD* r) {  // 4 rows of 3, lane 3 unspecified
  r[0] = (VecD)_mm256_loadu_pd(s); r[1] = (VecD)_mm256_loadu_pd(s + 3);
  r[2] = (VecD)_mm256_loadu_pd(s + 6);
  r[3] = (VecD)last_row(s + 9);
}

// drift_scalar for DEs p .. p + 3 in lanes, the same arithmetic lane by lane (false, nothing
// written: a rotation step |Δt ω½|² ≥ 1e-2 in some lane, left to drift_scalar's libm branch)
JAXDEM_INLINE bool drift4(const Args3<double>& a, int64_t p) {
  using V = VecD;
  const V h = cst<V>(0.5 * a.dt), dt = cst<V>(a.dt);
  V v0[3], f0[3], w0[3], t0[3], u0[3], vh[3], wh[3], uo[3];
  load_rows3(a.v0 + 3 * p, v0); load_rows3(a.f0 + 3 * p, f0);
  load_rows3(a.w0 + 3 * p, w0); load_rows3(a.tau0 + 3 * p, t0);
  const V im = (V)_mm256_loadu_pd(a.inv_m + p), iJ = (V)_mm256_loadu_pd(a.inv_J + p);
  for (int c = 0; c < 3; ++c) {
    vh[c] = v0[c] + h * f0[c] * im;
    wh[c] = w0[c] + h * t0[c] * iJ;
  }
  const V rx = dt * wh[0], ry = dt * wh[1], rz = dt * wh[2];
  const V t2 = rx * rx + ry * ry + rz * rz;
  if (!all_lanes(t2 < cst<V>(1e-2))) return false;
  load_rows3(a.u0 + 3 * p, u0);
  const V fixed = lanes_of_bools(a.fixed + p), moving = lanes_of_bools(a.moving + p);
  const V pu = (V)_mm256_and_pd((__m256d)moving, _mm256_set1_pd(a.U));
  for (int c = 0; c < 3; ++c) {
    const V x = u0[c] + dt * vh[c];
    uo[c] = a.axis == c ? (V)_mm256_blendv_pd((__m256d)x, (__m256d)pu, (__m256d)fixed) : x;
  }
  const auto tiny = t2 < cst<V>(1e-12);
  const V x2 = cst<V>(0.25) * t2;
  const V pw_t = cst<V>(1) + x2 * (cst<V>(-1.0 / 2) + x2 * (cst<V>(1.0 / 24) + x2 * (cst<V>(-1.0 / 720) + x2 * (cst<V>(1.0 / 40320)))));
  const V half_t = cst<V>(0.5) * (cst<V>(1) + x2 * (cst<V>(-1.0 / 6) + x2 * (cst<V>(1.0 / 120) + x2 * (cst<V>(-1.0 / 5040) + x2 * (cst<V>(1.0 / 362880))))));
  const V half = tiny ? cst<V>(0.5) - t2 / cst<V>(48) : half_t;
  const V pw = tiny ? cst<V>(1) - t2 / cst<V>(8) : pw_t;
  const V px = half * rx, py = half * ry, pz = half * rz;
  V q[4];
  const double* q0 = a.q0 + 4 * p;
  tr4(_mm256_loadu_pd(q0), _mm256_loadu_pd(q0 + 4), _mm256_loadu_pd(q0 + 8), _mm256_loadu_pd(q0 + 12), q);
  const V qw = q[0], qx = q[1], qy = q[2], qz = q[3];
  const V nw = pw * qw - px * qx - py * qy - pz * qz;
  const V nx = pw * qx + px * qw + py * qz - pz * qy;
  const V ny = pw * qy - px * qz + py * qw + pz * qx;
  const V nz = pw * qz + px * qy - py * qx + pz * qw;
  const V inv = cst<V>(1) / vsqrt(nw * nw + nx * nx + ny * ny + nz * nz);
  V r[4];
  tr4((__m256d)(nw * inv), (__m256d)(nx * inv), (__m256d)(ny * inv), (__m256d)(nz * inv), r);
  double* o = a.q_out + 4 * p;
  for (int k = 0; k < 4; ++k) _mm256_storeu_pd(o + 4 * k, (__m256d)r[k]);
  store_rows3(a.v_out + 3 * p, vh);
  store_rows3(a.w_out + 3 * p, wh);
  store_rows3(a.u_out + 3 * p, uo);
  return true;
}
#endif

// The drift of DEs lo .. hi − 1: 4 at a time in lanes where AVX2 holds 4 doubles (the
// scalar loop was latency-bound: ≈ 110 cycles of dependent root, division and series a DE)
template <typename T>
void drift(const Args3<T>& a, int64_t lo, int64_t hi) {
#if defined(__AVX2__) && !defined(__AVX512F__)
  if constexpr (std::is_same_v<T, double>) {
    for (; lo + 4 <= hi; lo += 4)
      if (!drift4(a, lo)) drift_scalar(a, lo, lo + 4);
  }
#endif
  drift_scalar(a, lo, hi);
}

template <typename T, bool BREAK, bool SCALED>
void bonds3_impl(const Args3<T>& a, int64_t lo, int64_t hi) {
  using V = typename Lanes<T>::V;
  constexpr int64_t W = sizeof(V) / sizeof(T);
  const V inv_A = cst<V>(0) + a.inv_A, rb_I = cst<V>(0) + a.rb_I, rb_Jt = cst<V>(0) + a.rb_Jt;
  for (int64_t b = lo; b < hi; b += W) {
    const int64_t nk = std::min(W, hi - b);  // nk < W: the chunk's last group
    bool any = false;
    for (int64_t l = 0; l < nk; ++l) any |= a.intact[b + l];
    if (!any) {  // a group already broken carries nothing: skip its law (fragmented samples)
      for (int64_t l = 0; l < nk; ++l) a.intact_out[b + l] = false;
      std::fill(a.ends + 9 * b, a.ends + 9 * (b + nk), T(0));
      continue;
    }
    Group3<V> G;
    load_group(a, b, nk, G);
#ifdef JAXDEM_MCA_SERIES  // bench/law_mca.py: llvm-mca's region, the float64 law
    if constexpr (std::is_same_v<T, double> && BREAK && !SCALED) __asm__ volatile("# LLVM-MCA-BEGIN law");
#endif
    Kin3<V> K;
    kinematics3(G.du, G.qi, G.qj, G.L0, G.C0, K);
    V fi[3], mi[3], mj[3], N, Tq, M2;
    if (small_rotations(K)) {
      end_rotations<true>(K);
      loads3<true>(K, G.ka, G.kt, G.kb, fi, mi, mj, N, Tq, M2);
    } else {
      end_rotations<false>(K);
      loads3<false>(K, G.ka, G.kt, G.kb, fi, mi, mj, N, Tq, M2);
    }
    to_world(G.C0, fi);
    to_world(G.C0, mi);
    to_world(G.C0, mj);
    V seq = cst<V>(0);
    if constexpr (BREAK) {
      const V sn = N * inv_A + vsqrt(M2) * rb_I;
      const V tq = vabs(Tq) * rb_Jt;
      seq = cst<V>(0.5) * (sn + vsqrt(sn * sn + cst<V>(4) * (tq * tq)));
    }
#ifdef JAXDEM_MCA_SERIES
    if constexpr (std::is_same_v<T, double> && BREAK && !SCALED) __asm__ volatile("# LLVM-MCA-END law");
#endif
    store_group<T, BREAK, SCALED>(a, b, nk, fi, mi, mj, seq);
  }
}

template <typename T>
void energies(const Args3<T>& a, int64_t lo, int64_t hi) {
  for (int64_t b = lo; b < hi; ++b) {
    const int64_t i = a.bi[b], j = a.bj[b];
    const T du[3] = {a.u[3 * j] - a.u[3 * i], a.u[3 * j + 1] - a.u[3 * i + 1],
                     a.u[3 * j + 2] - a.u[3 * i + 2]};
    Kin3<T> K;
    kinematics3(du, a.q + 4 * i, a.q + 4 * j, a.L0[b], a.frame + 9 * b, K);
    end_rotations<false>(K);
    const T tw = K.tj[0] - K.ti[0];
    T bend = T(0);
    #pragma GCC unroll 16
    for (int c = 1; c < 3; ++c) bend += K.ti[c] * K.ti[c] + K.ti[c] * K.tj[c] + K.tj[c] * K.tj[c];
    a.energy[b] = T(0.5) * a.ka[b] * K.ext * K.ext + T(0.5) * a.kt[b] * tw * tw + a.kb[b] * bend;
  }
}

template <typename T>
void bonds(const Args3<T>& a, int64_t lo, int64_t hi) {
  if (a.energy) energies(a, lo, hi);
  else if (!a.breaking) bonds3_impl<T, false, false>(a, lo, hi);
  else if (a.sscale) bonds3_impl<T, true, true>(a, lo, hi);
  else bonds3_impl<T, true, false>(a, lo, hi);
}

template <typename T>
void particles_scalar(const Args3<T>& a, int64_t lo, int64_t hi) {
  for (int64_t p = lo; p < hi; ++p) {
    const int32_t* row = a.table + p * a.k;
    T s[6] = {0, 0, 0, 0, 0, 0};
    for (int64_t r = 0; r < a.k; ++r) {
      const int64_t e = row[r];  // bond e's i end, or bond e − M's j end (2M: the zero record)
      const bool side = e >= a.m;
      const T* rec = a.ends + 9 * (side ? e - a.m : e);
      const T sg = side ? T(-1) : T(1);  // x + (−1)·y == x − y: the 12-value record's sums
      const T* mom = rec + (side ? 6 : 3);
      #pragma GCC unroll 16
      for (int c = 0; c < 3; ++c) {
        s[c] += sg * rec[c];
        s[3 + c] += mom[c];
      }
    }
    #pragma GCC unroll 16
    for (int c = 0; c < 3; ++c) {
      a.f[3 * p + c] = s[c];
      a.tau[3 * p + c] = s[3 + c];
    }
    if (a.v_out) {
      const T h = T(0.5) * a.dt;
      const T pv = a.moving[p] ? a.V : T(0);
      #pragma GCC unroll 16
      for (int c = 0; c < 3; ++c) {
        const T vc = a.v_out[3 * p + c] + h * s[c] * a.inv_m[p];
        a.v_out[3 * p + c] = (a.fixed[p] && a.axis == c) ? pv : vc;
        a.w_out[3 * p + c] = a.w_out[3 * p + c] + h * s[3 + c] * a.inv_J[p];
      }
    }
  }
}

#if defined(__AVX2__) && !defined(__AVX512F__)
// particles_scalar for DEs p .. p + 3, each DE's sums as one row in a register (the same
// additions in the same order, lane by lane), rows stored back without a transpose
JAXDEM_INLINE void particles4(const Args3<double>& a, int64_t p) {
  VecD sf[4], sm[4];
  for (int l = 0; l < 4; ++l) {
    const int32_t* row = a.table + (p + l) * a.k;
    __m256d f = _mm256_setzero_pd(), mo = _mm256_setzero_pd();
    for (int64_t r = 0; r < a.k; ++r) {
      const int64_t e = row[r];
      const bool side = e >= a.m;
      const double* rec = a.ends + 9 * (side ? e - a.m : e);
      // 4 values from 3: the 4th is the next record's or, past the zero record M, the
      // buffer's slack (2M + 1 rows of 6 ≥ 9M + 10 values for M ≥ 2); lane 3 is not used
      f = _mm256_fmadd_pd(_mm256_set1_pd(side ? -1.0 : 1.0), _mm256_loadu_pd(rec), f);
      mo = _mm256_add_pd(mo, _mm256_loadu_pd(rec + (side ? 6 : 3)));
    }
    sf[l] = (VecD)f; sm[l] = (VecD)mo;
  }
  store_rows(a.f + 3 * p, sf);
  store_rows(a.tau + 3 * p, sm);
  if (!a.v_out) return;
  const VecD h = cst<VecD>(0.5 * a.dt);
  const __m256d on_axis = _mm256_castsi256_pd(
      _mm256_cmpeq_epi64(_mm256_set_epi64x(3, 2, 1, 0), _mm256_set1_epi64x(a.axis)));
  VecD v[4], w[4];
  load_rows(a.v_out + 3 * p, v);
  load_rows(a.w_out + 3 * p, w);
  for (int l = 0; l < 4; ++l) {
    const VecD vc = v[l] + h * sf[l] * cst<VecD>(a.inv_m[p + l]);
    const VecD pv = cst<VecD>(a.moving[p + l] ? a.V : 0.0);
    v[l] = a.fixed[p + l] ? (VecD)_mm256_blendv_pd((__m256d)vc, (__m256d)pv, on_axis) : vc;
    w[l] = w[l] + h * sm[l] * cst<VecD>(a.inv_J[p + l]);
  }
  store_rows(a.v_out + 3 * p, v);
  store_rows(a.w_out + 3 * p, w);
}
#endif

// The DE pass (reduction of the bond records + second half kick) of DEs lo .. hi − 1
template <typename T>
void particles(const Args3<T>& a, int64_t lo, int64_t hi) {
#if defined(__AVX2__) && !defined(__AVX512F__)
  if constexpr (std::is_same_v<T, double>)
    if (a.m >= 2)
      for (; lo + 4 <= hi; lo += 4) particles4(a, lo);
#endif
  particles_scalar(a, lo, hi);
}

std::atomic<int64_t> g_ns{0}, g_calls{0};  // time inside the force pass (bench/step.py)

// Work shared by the caller and the pool's workers: chunks are claimed from atomic
// counters, so any order of arrival finishes — a worker that wakes late just finds
// fewer chunks (or none) left, and the caller never waits for one that has not started.
template <typename A>  // Args<T> (2D) or Args3<T> (3D): drift, bonds, particles overloaded
struct Shared {
  const A* a;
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

// The 3D step as a pipeline instead of three phases with barriers between them: a task is
// a chunk of one phase, run by whichever thread finds it ready — a DE chunk once every
// bond in its table rows is done (and its own drift), a bond chunk once both ends of each
// of its bonds have drifted, a drift chunk at any time; DE chunks first, then bonds, then
// drift. The drift and the DE pass are memory-bound and the bonds compute-bound, so the
// threads overlap the two kinds instead of sharing the bandwidth in the same phase
// (bench/ab_step.py, 46³ lattice, float64: 0.90 of the barrier pass's time; giving the
// threads different orders measured the same). Readiness is read from prefix counters
// (the chunks done in a row from the first), so it needs no order of completion; a sample
// not ordered in space only makes the DE pass wait longer, never changes a result.
template <typename T>
struct Pipe3 {
  const Args3<T>* a;
  int64_t B, D, n_bc, n_dc;  // chunk sizes (bonds, DEs) and counts
  bool drift;
  std::unique_ptr<std::atomic<uint8_t>[]> drift_done, bond_done;
  std::unique_ptr<std::atomic<int64_t>[]> bond_need, de_need;  // -1: not yet computed
  std::atomic<int64_t> next_drift{0}, next_bond{0}, next_de{0};
  std::atomic<int64_t> drift_prefix{0}, bond_prefix{0}, de_done{0};

  Pipe3(const Args3<T>& args, int64_t bond_chunk, int64_t de_chunk)
      : a(&args), B(bond_chunk), D(de_chunk), n_bc((args.m + B - 1) / B), n_dc((args.n + D - 1) / D),
        drift(args.v_out != nullptr), drift_done(new std::atomic<uint8_t>[n_dc]),
        bond_done(new std::atomic<uint8_t>[n_bc]), bond_need(new std::atomic<int64_t>[n_bc]),
        de_need(new std::atomic<int64_t>[n_dc]) {
    for (int64_t c = 0; c < n_bc; ++c) { bond_done[c].store(0); bond_need[c].store(-1); }
    for (int64_t d = 0; d < n_dc; ++d) { drift_done[d].store(0); de_need[d].store(-1); }
    if (!drift) drift_prefix.store(n_dc);
  }

  static void advance(std::atomic<int64_t>& prefix, std::atomic<uint8_t>* done, int64_t n) {
    int64_t p = prefix.load(std::memory_order_acquire);
    while (p < n && done[p].load(std::memory_order_acquire))
      if (prefix.compare_exchange_weak(p, p + 1, std::memory_order_acq_rel)) ++p;
  }
  // DEs [0, x) a bond chunk reads: 1 + its largest end
  int64_t need_of_bonds(int64_t c) {
    int64_t x = bond_need[c].load(std::memory_order_relaxed);
    if (x >= 0) return x;
    x = 0;
    for (int64_t b = c * B, e = std::min(a->m, (c + 1) * B); b < e; ++b)
      x = std::max<int64_t>(x, 1 + std::max(a->bi[b], a->bj[b]));
    bond_need[c].store(x, std::memory_order_relaxed);
    return x;
  }
  // bonds [0, x) a DE chunk reads: 1 + the largest bond of its table rows (2M: none)
  int64_t need_of_des(int64_t d) {
    int64_t x = de_need[d].load(std::memory_order_relaxed);
    if (x >= 0) return x;
    x = 0;
    const int32_t* t = a->table + d * D * a->k;
    for (int64_t r = 0, e = (std::min(a->n, (d + 1) * D) - d * D) * a->k; r < e; ++r) {
      const int64_t v = t[r];
      x = std::max<int64_t>(x, v < a->m ? v + 1 : (v < 2 * a->m ? v - a->m + 1 : 0));
    }
    de_need[d].store(x, std::memory_order_relaxed);
    return x;
  }
  template <typename Ready, typename Run>
  bool claim(std::atomic<int64_t>& next, int64_t count, Ready ready, Run run) {
    int64_t c = next.load(std::memory_order_relaxed);
    if (c >= count || !ready(c)) return false;
    if (next.compare_exchange_strong(c, c + 1, std::memory_order_relaxed)) run(c);
    return true;
  }

  static void run(void* self) { static_cast<Pipe3*>(self)->work(); }
  void work() {
    auto lo_hi = [](int64_t c, int64_t size, int64_t n) {
      return std::make_pair(c * size, std::min(n, (c + 1) * size));
    };
    auto de = [&] {
      return claim(next_de, n_dc,
                   [&](int64_t d) {
                     const int64_t bp = bond_prefix.load(std::memory_order_acquire);
                     return drift_prefix.load(std::memory_order_acquire) > d &&
                            (bp == n_bc || bp * B >= need_of_des(d));
                   },
                   [&](int64_t d) {
                     auto [lo, hi] = lo_hi(d, D, a->n);
                     particles(*a, lo, hi);
                     de_done.fetch_add(1, std::memory_order_acq_rel);
                   });
    };
    auto bond = [&] {
      return claim(next_bond, n_bc,
                   [&](int64_t c) {
                     const int64_t dp = drift_prefix.load(std::memory_order_acquire);
                     return dp == n_dc || dp * D >= need_of_bonds(c);
                   },
                   [&](int64_t c) {
                     auto [lo, hi] = lo_hi(c, B, a->m);
                     bonds(*a, lo, hi);
                     bond_done[c].store(1, std::memory_order_release);
                     advance(bond_prefix, bond_done.get(), n_bc);
                   });
    };
    auto dr = [&] {
      return drift && claim(next_drift, n_dc, [](int64_t) { return true; },
                            [&](int64_t d) {
                              auto [lo, hi] = lo_hi(d, D, a->n);
                              ::drift(*a, lo, hi);
                              drift_done[d].store(1, std::memory_order_release);
                              advance(drift_prefix, drift_done.get(), n_dc);
                            });
    };
    // until every DE chunk and every bond chunk is done (a bond in no table row — batch
    // padding — is needed by no DE chunk, but its mask is still written)
    while (de_done.load(std::memory_order_acquire) < n_dc ||
           bond_prefix.load(std::memory_order_acquire) < n_bc) {
      if (!(de() || bond() || dr())) cpu_relax();
    }
  }
};

// the phases one after another, each shared by the pool (2D, the energy pass)
template <typename A>
void run_barrier(A& a) {
  Shared<A> sh;
  sh.a = &a;
  sh.bond_chunk = 2048;
  sh.de_chunk = 1024;
  sh.n_bond_chunks = (a.m + sh.bond_chunk - 1) / sh.bond_chunk;
  sh.n_de_chunks = a.energy ? 0 : (a.n + sh.de_chunk - 1) / sh.de_chunk;
  sh.n_drift_chunks = a.v_out ? sh.n_de_chunks : 0;
  Pool::get().run(&Shared<A>::run, &sh);
}

template <typename A>
void run_pass(A& a) {
  using T = typename A::Real;
  if (a.ends) {
    T* pad = a.ends + A::kPad * a.m;
    for (int c = 0; c < A::kPadLen; ++c) pad[c] = T(0);
  }
  const auto t0 = std::chrono::steady_clock::now();
  bool piped = false;
  if constexpr (std::is_same_v<A, Args3<T>>) {
    if (!a.energy) {
      Pipe3<T> pipe(a, 1024, 512);
      Pool::get().run(&Pipe3<T>::run, &pipe);
      piped = true;
    }
  }
  if (!piped) run_barrier(a);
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
                  ffi::Buffer<DT> sscale, ffi::Buffer<DT> scalars, bool breaking, bool scaled,
                  ffi::ResultBuffer<DT> f,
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
  bt.check(sscale.element_count(), scaled ? m : 1);
  bt.check(tau->element_count(), n);
  bt.check(intact_out->element_count(), m); bt.check(ends->element_count(), 3 * (2 * m + 1));
  if (!bt.ok || bt.k == 0)
    return ffi::Error::InvalidArgument("jaxdem beam kernel: inconsistent shapes");
  for (int64_t b = 0; b < bt.B; ++b) {
    Args<T> a = member_args<T>(member<const T>(u, b, 2 * n), member<const T>(theta, b, n),
                               intact, bi, bj, d0, L0, ka, kb, table,
                               member<const T>(scalars, b, 3), breaking, bt, b, &*f, &*tau,
                               &*intact_out, &*ends);
    a.sscale = scaled ? member<const T>(sscale, b, m) : nullptr;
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
                ffi::Buffer<DT> sscale, ffi::Buffer<DT> inv_m, ffi::Buffer<DT> inv_J,
                ffi::Buffer<ffi::PRED> fixed, ffi::Buffer<ffi::PRED> moving,
                ffi::Buffer<DT> scalars, bool breaking, bool scaled, int64_t axis,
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
  bt.check(sscale.element_count(), scaled ? m : 1);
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
    a.sscale = scaled ? member<const T>(sscale, b, m) : nullptr;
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

// --- 3D handlers -------------------------------------------------------------------------

template <typename QBuf, typename L0Buf>
Batch batch_of3(const QBuf& q, const L0Buf& L0) {  // q: (..., N, 4)
  Batch bt;
  const auto qd = q.dimensions();
  bt.n = qd.size() >= 2 ? qd[qd.size() - 2] : 0;
  bt.B = bt.n ? q.element_count() / (4 * bt.n) : 1;
  const auto ld = L0.dimensions();
  bt.m = ld.size() ? ld[ld.size() - 1] : 1;
  return bt;
}

template <typename T, typename F, typename P, typename I>
void bond_args3(Args3<T>& a, const P& intact, const I& bi, const I& bj, const F& d0,
                const F& L0, const F& ka, const F& kt, const F& kb, const F& frame,
                const F& sscale, bool scaled, const I& table, const T* sc, bool breaking,
                const Batch& bt, int64_t b) {
  const int64_t n = bt.n, m = bt.m;
  a.intact = member<const bool>(intact, b, m);
  a.bi = member<const int32_t>(bi, b, m); a.bj = member<const int32_t>(bj, b, m);
  a.d0 = member<const T>(d0, b, 3 * m); a.L0 = member<const T>(L0, b, m);
  a.ka = member<const T>(ka, b, m); a.kt = member<const T>(kt, b, m);
  a.kb = member<const T>(kb, b, m); a.frame = member<const T>(frame, b, 9 * m);
  a.sscale = scaled ? member<const T>(sscale, b, m) : nullptr;
  a.table = member<const int32_t>(table, b, n * bt.k);
  a.inv_A = sc[0]; a.rb_I = sc[1]; a.strength = sc[2]; a.rb_Jt = sc[3];
  a.breaking = breaking;
  a.n = n; a.m = m; a.k = bt.k;
}

template <typename F, typename P, typename I>
void check_bonds3(Batch& bt, const P& intact, const I& bi, const I& bj, const F& d0,
                  const F& L0, const F& ka, const F& kt, const F& kb, const F& frame,
                  const F& sscale, bool scaled, const I& table) {
  const auto tdims = table.dimensions();
  bt.k = tdims.size() >= 2 ? tdims[tdims.size() - 1] : 0;
  bt.check(intact.element_count(), bt.m); bt.check(bi.element_count(), bt.m);
  bt.check(bj.element_count(), bt.m); bt.check(d0.element_count(), 3 * bt.m);
  bt.check(L0.element_count(), bt.m); bt.check(ka.element_count(), bt.m);
  bt.check(kt.element_count(), bt.m); bt.check(kb.element_count(), bt.m);
  bt.check(frame.element_count(), 9 * bt.m);
  bt.check(sscale.element_count(), scaled ? bt.m : 1);
  bt.check(table.element_count(), bt.n * bt.k);
  bt.ok = bt.ok && bt.k > 0;
}

// Forces of the configuration (u, q): scalars = [1/A, R_B/I, σ_B^f, R_B/J_t].
template <ffi::DataType DT>
ffi::Error Forces3(ffi::Buffer<DT> u, ffi::Buffer<DT> q, ffi::Buffer<ffi::PRED> intact,
                   ffi::Buffer<ffi::S32> bi, ffi::Buffer<ffi::S32> bj, ffi::Buffer<DT> d0,
                   ffi::Buffer<DT> L0, ffi::Buffer<DT> ka, ffi::Buffer<DT> kt,
                   ffi::Buffer<DT> kb, ffi::Buffer<DT> frame, ffi::Buffer<DT> sscale,
                   ffi::Buffer<ffi::S32> table, ffi::Buffer<DT> scalars, bool breaking,
                   bool scaled, ffi::ResultBuffer<DT> f, ffi::ResultBuffer<DT> tau,
                   ffi::ResultBuffer<ffi::PRED> intact_out, ffi::ResultBuffer<DT> ends) {
  using T = ffi::NativeType<DT>;
  Batch bt = batch_of3(q, L0);
  const int64_t n = bt.n, m = bt.m;
  check_bonds3(bt, intact, bi, bj, d0, L0, ka, kt, kb, frame, sscale, scaled, table);
  bt.check(u.element_count(), 3 * n); bt.check(scalars.element_count(), 4);
  bt.check(f->element_count(), 3 * n); bt.check(tau->element_count(), 3 * n);
  bt.check(intact_out->element_count(), m); bt.check(ends->element_count(), 6 * (2 * m + 1));
  if (!bt.ok) return ffi::Error::InvalidArgument("jaxdem 3D beam kernel: inconsistent shapes");
  for (int64_t b = 0; b < bt.B; ++b) {
    Args3<T> a;
    bond_args3<T>(a, intact, bi, bj, d0, L0, ka, kt, kb, frame, sscale, scaled, table,
                  member<const T>(scalars, b, 4), breaking, bt, b);
    a.u = member<const T>(u, b, 3 * n); a.q = member<const T>(q, b, 4 * n);
    a.f = member<T>(&*f, b, 3 * n); a.tau = member<T>(&*tau, b, 3 * n);
    a.intact_out = member<bool>(&*intact_out, b, m);
    a.ends = member<T>(&*ends, b, 6 * (2 * m + 1));
    run_pass(a);
  }
  return ffi::Error::Success();
}

// One velocity-Verlet step in 3D: scalars = [1/A, R_B/I, σ_B^f, R_B/J_t, Δt, U, V].
template <ffi::DataType DT>
ffi::Error Step3(ffi::Buffer<DT> u, ffi::Buffer<DT> q, ffi::Buffer<DT> v,
                 ffi::Buffer<DT> omega, ffi::Buffer<DT> f0, ffi::Buffer<DT> tau0,
                 ffi::Buffer<ffi::PRED> intact, ffi::Buffer<ffi::S32> bi,
                 ffi::Buffer<ffi::S32> bj, ffi::Buffer<DT> d0, ffi::Buffer<DT> L0,
                 ffi::Buffer<DT> ka, ffi::Buffer<DT> kt, ffi::Buffer<DT> kb,
                 ffi::Buffer<DT> frame, ffi::Buffer<DT> sscale, ffi::Buffer<ffi::S32> table,
                 ffi::Buffer<DT> inv_m, ffi::Buffer<DT> inv_J, ffi::Buffer<ffi::PRED> fixed,
                 ffi::Buffer<ffi::PRED> moving, ffi::Buffer<DT> scalars, bool breaking,
                 bool scaled, int64_t axis, ffi::ResultBuffer<DT> u_out,
                 ffi::ResultBuffer<DT> q_out, ffi::ResultBuffer<DT> v_out,
                 ffi::ResultBuffer<DT> w_out, ffi::ResultBuffer<DT> f,
                 ffi::ResultBuffer<DT> tau, ffi::ResultBuffer<ffi::PRED> intact_out,
                 ffi::ResultBuffer<DT> ends) {
  using T = ffi::NativeType<DT>;
  Batch bt = batch_of3(q, L0);
  const int64_t n = bt.n, m = bt.m;
  check_bonds3(bt, intact, bi, bj, d0, L0, ka, kt, kb, frame, sscale, scaled, table);
  bt.check(u.element_count(), 3 * n); bt.check(v.element_count(), 3 * n);
  bt.check(omega.element_count(), 3 * n); bt.check(f0.element_count(), 3 * n);
  bt.check(tau0.element_count(), 3 * n);
  bt.check(inv_m.element_count(), n); bt.check(inv_J.element_count(), n);
  bt.check(fixed.element_count(), n); bt.check(moving.element_count(), n);
  bt.check(scalars.element_count(), 7);
  bt.check(u_out->element_count(), 3 * n); bt.check(q_out->element_count(), 4 * n);
  bt.check(v_out->element_count(), 3 * n); bt.check(w_out->element_count(), 3 * n);
  bt.check(f->element_count(), 3 * n); bt.check(tau->element_count(), 3 * n);
  bt.check(intact_out->element_count(), m); bt.check(ends->element_count(), 6 * (2 * m + 1));
  if (!bt.ok) return ffi::Error::InvalidArgument("jaxdem 3D beam kernel: inconsistent shapes");
  if (axis < 0 || axis > 2)
    return ffi::Error::InvalidArgument("jaxdem 3D beam kernel: the prescribed axis must be 0, 1 or 2");
  for (int64_t b = 0; b < bt.B; ++b) {
    const T* sc = member<const T>(scalars, b, 7);
    Args3<T> a;
    bond_args3<T>(a, intact, bi, bj, d0, L0, ka, kt, kb, frame, sscale, scaled, table, sc,
                  breaking, bt, b);
    // the bond pass reads the drifted u, q (u_out, q_out), written by the drift phase
    a.u = member<const T>(&*u_out, b, 3 * n); a.q = member<const T>(&*q_out, b, 4 * n);
    a.f = member<T>(&*f, b, 3 * n); a.tau = member<T>(&*tau, b, 3 * n);
    a.intact_out = member<bool>(&*intact_out, b, m);
    a.ends = member<T>(&*ends, b, 6 * (2 * m + 1));
    a.u0 = member<const T>(u, b, 3 * n); a.q0 = member<const T>(q, b, 4 * n);
    a.v0 = member<const T>(v, b, 3 * n); a.w0 = member<const T>(omega, b, 3 * n);
    a.f0 = member<const T>(f0, b, 3 * n); a.tau0 = member<const T>(tau0, b, 3 * n);
    a.inv_m = member<const T>(inv_m, b, n); a.inv_J = member<const T>(inv_J, b, n);
    a.fixed = member<const bool>(fixed, b, n); a.moving = member<const bool>(moving, b, n);
    a.axis = axis;
    a.dt = sc[4]; a.U = sc[5]; a.V = sc[6];
    a.u_out = member<T>(&*u_out, b, 3 * n); a.q_out = member<T>(&*q_out, b, 4 * n);
    a.v_out = member<T>(&*v_out, b, 3 * n); a.w_out = member<T>(&*w_out, b, 3 * n);
    run_pass(a);
  }
  return ffi::Error::Success();
}

// Unmasked energy of every bond at (u, q).
template <ffi::DataType DT>
ffi::Error Energy3(ffi::Buffer<DT> u, ffi::Buffer<DT> q, ffi::Buffer<ffi::S32> bi,
                   ffi::Buffer<ffi::S32> bj, ffi::Buffer<DT> d0, ffi::Buffer<DT> L0,
                   ffi::Buffer<DT> ka, ffi::Buffer<DT> kt, ffi::Buffer<DT> kb,
                   ffi::Buffer<DT> frame, ffi::ResultBuffer<DT> energy) {
  using T = ffi::NativeType<DT>;
  Batch bt = batch_of3(q, L0);
  const int64_t n = bt.n, m = bt.m;
  bt.check(u.element_count(), 3 * n); bt.check(bi.element_count(), m);
  bt.check(bj.element_count(), m); bt.check(d0.element_count(), 3 * m);
  bt.check(ka.element_count(), m); bt.check(kt.element_count(), m);
  bt.check(kb.element_count(), m); bt.check(frame.element_count(), 9 * m);
  bt.check(energy->element_count(), m);
  if (!bt.ok) return ffi::Error::InvalidArgument("jaxdem 3D beam kernel: inconsistent shapes");
  for (int64_t b = 0; b < bt.B; ++b) {
    Args3<T> a;
    a.u = member<const T>(u, b, 3 * n); a.q = member<const T>(q, b, 4 * n);
    a.bi = member<const int32_t>(bi, b, m); a.bj = member<const int32_t>(bj, b, m);
    a.d0 = member<const T>(d0, b, 3 * m); a.L0 = member<const T>(L0, b, m);
    a.ka = member<const T>(ka, b, m); a.kt = member<const T>(kt, b, m);
    a.kb = member<const T>(kb, b, m); a.frame = member<const T>(frame, b, 9 * m);
    a.n = n; a.m = m;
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
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<ffi::S32>>()                           \
      .Arg<ffi::Buffer<DT>>() /* strength_scale (M,), or (1,) unused */

// The force pass and the step, for a bond-argument list BONDS (2D or 3D); the rotation
// is θ (N,) in 2D and the quaternion q (N, 4) in 3D.
#define JAXDEM_BIND_FORCES_OF(DT, BONDS)                                     \
  ffi::Ffi::Bind()                                                           \
      .Arg<ffi::Buffer<DT>>() /* u */                                        \
      .Arg<ffi::Buffer<DT>>() /* rotation */                                 \
      BONDS                                                                  \
      .Arg<ffi::Buffer<DT>>() /* scalars */                                  \
      .Attr<bool>("breaking")                                                \
      .Attr<bool>("scaled")                                                  \
      .Ret<ffi::Buffer<DT>>() /* f */                                        \
      .Ret<ffi::Buffer<DT>>() /* tau */                                      \
      .Ret<ffi::Buffer<ffi::PRED>>() /* intact */                            \
      .Ret<ffi::Buffer<DT>>() /* ends */

#define JAXDEM_BIND_STEP_OF(DT, BONDS)                                       \
  ffi::Ffi::Bind()                                                           \
      .Arg<ffi::Buffer<DT>>() /* u */                                        \
      .Arg<ffi::Buffer<DT>>() /* rotation */                                 \
      .Arg<ffi::Buffer<DT>>() /* v */                                        \
      .Arg<ffi::Buffer<DT>>() /* omega */                                    \
      .Arg<ffi::Buffer<DT>>() /* f */                                        \
      .Arg<ffi::Buffer<DT>>() /* tau */                                      \
      BONDS                                                                  \
      .Arg<ffi::Buffer<DT>>() /* inv_m */                                    \
      .Arg<ffi::Buffer<DT>>() /* inv_J */                                    \
      .Arg<ffi::Buffer<ffi::PRED>>() /* fixed */                             \
      .Arg<ffi::Buffer<ffi::PRED>>() /* moving */                            \
      .Arg<ffi::Buffer<DT>>() /* scalars */                                  \
      .Attr<bool>("breaking")                                                \
      .Attr<bool>("scaled")                                                  \
      .Attr<int64_t>("axis")                                                 \
      .Ret<ffi::Buffer<DT>>().Ret<ffi::Buffer<DT>>() /* u, rotation */       \
      .Ret<ffi::Buffer<DT>>().Ret<ffi::Buffer<DT>>() /* v, omega */          \
      .Ret<ffi::Buffer<DT>>().Ret<ffi::Buffer<DT>>() /* f, tau */            \
      .Ret<ffi::Buffer<ffi::PRED>>() /* intact */                            \
      .Ret<ffi::Buffer<DT>>() /* ends */

#define JAXDEM_BIND_FORCES(DT) JAXDEM_BIND_FORCES_OF(DT, JAXDEM_BOND_ARGS(DT))
#define JAXDEM_BIND_STEP(DT) JAXDEM_BIND_STEP_OF(DT, JAXDEM_BOND_ARGS(DT))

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

// intact, i, j, d0, L0, k_axial, k_twist, k_bend, frame, strength_scale, table (3D)
#define JAXDEM_BOND3_ARGS(DT)                                                           \
  .Arg<ffi::Buffer<ffi::PRED>>().Arg<ffi::Buffer<ffi::S32>>().Arg<ffi::Buffer<ffi::S32>>() \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>()             \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>()             \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<ffi::S32>>()

#define JAXDEM_BIND_FORCES3(DT) JAXDEM_BIND_FORCES_OF(DT, JAXDEM_BOND3_ARGS(DT))
#define JAXDEM_BIND_STEP3(DT) JAXDEM_BIND_STEP_OF(DT, JAXDEM_BOND3_ARGS(DT))

#define JAXDEM_BIND_ENERGY3(DT)                                                         \
  ffi::Ffi::Bind()                                                                      \
      .Arg<ffi::Buffer<DT>>() /* u */                                                   \
      .Arg<ffi::Buffer<DT>>() /* q */                                                   \
      .Arg<ffi::Buffer<ffi::S32>>().Arg<ffi::Buffer<ffi::S32>>() /* i, j */             \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>() /* d0, L0 */                       \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>() /* k_axial, k_twist */             \
      .Arg<ffi::Buffer<DT>>().Arg<ffi::Buffer<DT>>() /* k_bend, frame */                \
      .Ret<ffi::Buffer<DT>>() /* U per bond */

XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_beam_forces3_f64, Forces3<ffi::F64>, JAXDEM_BIND_FORCES3(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_beam_forces3_f32, Forces3<ffi::F32>, JAXDEM_BIND_FORCES3(ffi::F32));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_verlet_step3_f64, Step3<ffi::F64>, JAXDEM_BIND_STEP3(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_verlet_step3_f32, Step3<ffi::F32>, JAXDEM_BIND_STEP3(ffi::F32));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_bond_energy3_f64, Energy3<ffi::F64>, JAXDEM_BIND_ENERGY3(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(jaxdem_bond_energy3_f32, Energy3<ffi::F32>, JAXDEM_BIND_ENERGY3(ffi::F32));

// Seconds spent in the force pass and the number of passes since the last reset.
extern "C" void jaxdem_kernel_stats(double* seconds, int64_t* calls, int reset) {
  *seconds = 1e-9 * static_cast<double>(g_ns.load());
  *calls = g_calls.load();
  if (reset) {
    g_ns.store(0);
    g_calls.store(0);
  }
}
