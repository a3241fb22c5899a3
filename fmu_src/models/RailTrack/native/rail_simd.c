/* railgreen native runtime: which instruction set the hot loops run on (see rail_simd.h). */
#include "rail_simd.h"

#include <stdlib.h>

static int cpu_has_avx2(void)
{
#if defined(__GNUC__) && defined(__x86_64__)
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0; /* libgcc checks the OS's saving of the AVX registers too */
#else
    return 0;
#endif
}

int rg_wide_vectors(void)
{
    const char *forced = getenv("RAILGREEN_SIMD");
    return cpu_has_avx2() && !(forced != NULL && strcmp(forced, "sse2") == 0);
}
