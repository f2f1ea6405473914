#pragma once
// For the core's hot loops that vectorise: on x86-64 (GCC) the function is also built for AVX2
// and the wider version is chosen at load time where the CPU has it, so the baseline build
// still runs everywhere. Elsewhere (ARM boards, clang) it is the plain function.
// Not under the sanitizers, whose run-time the load-time choice (an ifunc) would run before.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && \
    !defined(__SANITIZE_THREAD__)
#define STEREOISP_VECTOR_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define STEREOISP_VECTOR_CLONES
#endif
