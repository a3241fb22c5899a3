/*
 * railgreen native runtime: the 4-double vectors of the hot loops, and the instruction set they run on.
 *
 * The hot loops (the near lags in rail_stream.c, the pole states in rail_far.c) are written once, on GCC/Clang
 * vectors of 4 doubles, as always-inlined bodies; each is compiled twice, inside a plain entry point (x86-64
 * baseline: GCC splits each 4-double operation into two SSE2 ones) and inside an AVX2 entry point (one
 * 256-bit operation), and a dispatcher takes the AVX2 one when the CPU has it. The vectors only do lane-wise
 * IEEE operations (no FMA: -ffp-contract=off, and the AVX2 target does not enable FMA), so both entry points
 * give the same bits: the choice is a matter of speed alone, and RAILGREEN_SIMD=sse2 in the environment forces
 * the plain one (the tests compare the two).
 */
#ifndef RAIL_SIMD_H
#define RAIL_SIMD_H

#include <stdint.h>
#include <string.h>

typedef double rg_v4d __attribute__((vector_size(32)));

#define RG_LOAD4(p) ((rg_v4d){(p)[0], (p)[1], (p)[2], (p)[3]})
#define RG_STORE4(p, v)                                                            \
    do {                                                                           \
        rg_v4d stored_ = (v);                                                      \
        memcpy((p), &stored_, sizeof stored_);                                     \
    } while (0)
#define RG_SPLAT4(x) ((rg_v4d){(x), (x), (x), (x)})
#define RG_SUM4(v) (((v)[0] + (v)[1]) + ((v)[2] + (v)[3]))
/* Two complex values (re0, im0, re1, im1): their real parts (re0, re0, re1, re1) and imaginary parts. */
#define RG_RE4(v) ((rg_v4d){(v)[0], (v)[0], (v)[2], (v)[2]})
#define RG_IM4(v) ((rg_v4d){(v)[1], (v)[1], (v)[3], (v)[3]})
/* Lanes q..q+3 of a row of complex values, or with full = 0 the row's last complex value alone (lanes 2, 3 zero). */
#define RG_LOADN(p, full) ((full) ? RG_LOAD4(p) : (rg_v4d){(p)[0], (p)[1], 0.0, 0.0})
#define RG_STOREN(p, v, full)                                                      \
    do {                                                                           \
        rg_v4d stored_ = (v);                                                      \
        memcpy((p), &stored_, (full) ? sizeof stored_ : 2 * sizeof(double));       \
    } while (0)
/* `call` for each group of lanes of a row of n2 doubles (complex pairs): q_ its first lane, full_ 1 for the groups of
 * 4, then 0 for a last group of 2 (an odd number of complex values). */
#define RG_EACH_LANES(n2, call)                                                    \
    do {                                                                           \
        int64_t q_ = 0;                                                            \
        for (; q_ + 4 <= (n2); q_ += 4) {                                          \
            const int full_ = 1;                                                   \
            call;                                                                  \
        }                                                                          \
        if (q_ < (n2)) {                                                           \
            const int full_ = 0;                                                   \
            call;                                                                  \
        }                                                                          \
    } while (0)

/* A hot body: inlined into both entry points, so that each is compiled for its own instruction set. */
#define RG_HOT static inline __attribute__((always_inline))

#if defined(__GNUC__) && defined(__x86_64__)
#define RG_WIDE __attribute__((target("avx2")))
#else
#define RG_WIDE
#endif

/* The entry point `name(params)` of the hot body name##_body: its AVX2 compilation if `wide` (an expression of the
 * parameters) is true, else its plain one. */
#define RG_DISPATCH(name, params, args, wide)                                      \
    RG_WIDE static void name##_wide params { name##_body args; }                   \
    static void name##_plain params { name##_body args; }                          \
    static void name params                                                        \
    {                                                                              \
        if (wide) {                                                                \
            name##_wide args;                                                      \
        } else {                                                                   \
            name##_plain args;                                                     \
        }                                                                          \
    }

/* 1 if the hot loops can run on AVX2: the CPU and the OS support it and RAILGREEN_SIMD is not "sse2" (asked once
 * per kernel load: rg_kernel.wide). */
int rg_wide_vectors(void);

#endif
