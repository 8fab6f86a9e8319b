/* Allocation of the big per-particle buffers (hash, neighbour list, work
 * arrays), asking the kernel for transparent huge pages.
 *
 * Why: at N = 1e6 the stepping loop streams tens of MB per step through
 * buffers that glibc maps with 4 KiB pages; this machine's THP setting is
 * "madvise" (the common default), so those buffers never get 2 MiB pages
 * unless somebody asks.  numpy asks for its own arrays (x, v, f); these
 * wrappers ask for ours.  Measured at N = 1e6, one thread, interleaved A/B:
 * 54.6-58.0 -> 53.0-55.5 ns per particle-step (integrate 13.3-14.1 ->
 * 12.0-12.9).
 *
 * The advice is best effort and changes no value: without THP the pages are
 * plain ones, and a buffer below PYC_HUGE_MIN bytes comes from malloc.  Free
 * these blocks with pyc_free only (each carries a header saying which kind
 * it is). */
#ifndef PYC_MEM_H
#define PYC_MEM_H
#include <stdlib.h>
#include <stdint.h>
#include <string.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#define PYC_HUGE_MIN ((size_t)4 << 20)
/* every block starts with this header (64 bytes, so the data keep the
 * alignment of what is under them: a page for a mapping, 16 bytes for malloc) */
#define PYC_MEM_HDR ((size_t)64)
#define PYC_MEM_LIBC ((size_t)0x70796331u)   /* from malloc */
#define PYC_MEM_MAP  ((size_t)0x70796332u)   /* from mmap, advised */

/* Big blocks are mapped directly rather than taken from malloc: glibc serves
 * blocks below its (moving) mmap threshold from the heap, whose pages may be
 * touched already, and advice given after the first touch does nothing. */
#if defined(__linux__) && defined(MADV_HUGEPAGE) && defined(MAP_ANONYMOUS)
#define PYC_MEM_HUGE 1
#else
#define PYC_MEM_HUGE 0
#endif

static inline void *pyc_mem_wrap(void *base, size_t kind, size_t nbytes) {
    size_t *h = (size_t *)base;
    h[0] = kind;
    h[1] = nbytes;
    return (char *)base + PYC_MEM_HDR;
}

static inline void *pyc_malloc(size_t nbytes) {
    void *base;
    if (nbytes > (size_t)-1 - 2 * PYC_MEM_HDR)
        return NULL;
#if PYC_MEM_HUGE
    if (nbytes >= PYC_HUGE_MIN) {
        base = mmap(NULL, nbytes + PYC_MEM_HDR, PROT_READ | PROT_WRITE,
                    MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (base == MAP_FAILED)
            return NULL;
        (void)madvise(base, nbytes + PYC_MEM_HDR, MADV_HUGEPAGE);   /* advice only */
        return pyc_mem_wrap(base, PYC_MEM_MAP, nbytes);
    }
#endif
    base = malloc(nbytes + PYC_MEM_HDR);
    return base == NULL ? NULL : pyc_mem_wrap(base, PYC_MEM_LIBC, nbytes);
}

static inline void pyc_free(void *p) {
    size_t *h;
    if (p == NULL)
        return;
    h = (size_t *)((char *)p - PYC_MEM_HDR);
#if PYC_MEM_HUGE
    if (h[0] == PYC_MEM_MAP) {
        (void)munmap(h, h[1] + PYC_MEM_HDR);
        return;
    }
#endif
    free(h);
}

static inline void *pyc_calloc(size_t count, size_t size) {
    void *p;
    size_t nbytes;
    if (size != 0 && count > (size_t)-1 / size)
        return NULL;
    nbytes = count * size;
    p = pyc_malloc(nbytes);
    /* a fresh mapping reads as zeros already (and stays untouched) */
    if (p != NULL && ((size_t *)((char *)p - PYC_MEM_HDR))[0] != PYC_MEM_MAP)
        memset(p, 0, nbytes);
    return p;
}

/* realloc: the contents up to the smaller size are kept; on failure NULL is
 * returned and the old block is still owned by the caller.  Neither kind is
 * copied when it stays that kind: a mapping is moved by mremap (page tables,
 * no copy, no fresh page faults for what it held) and a malloc block by
 * realloc (which does the same for glibc's own mappings).  This matters at
 * the first list build, whose overflow buffers grow by half a dozen steps
 * each: at N = 1e6 copying them cost 0.1 s of the first step. */
static inline void *pyc_realloc(void *old, size_t nbytes) {
    size_t oldn, kind;
    size_t *h;
    void *p;
    if (old == NULL)
        return pyc_malloc(nbytes);
    if (nbytes > (size_t)-1 - 2 * PYC_MEM_HDR)
        return NULL;
    h = (size_t *)((char *)old - PYC_MEM_HDR);
    kind = h[0];
    oldn = h[1];
#if PYC_MEM_HUGE && defined(MREMAP_MAYMOVE)
    if (kind == PYC_MEM_MAP && nbytes >= PYC_HUGE_MIN) {
        p = mremap(h, oldn + PYC_MEM_HDR, nbytes + PYC_MEM_HDR, MREMAP_MAYMOVE);
        if (p == MAP_FAILED)
            return NULL;
        (void)madvise(p, nbytes + PYC_MEM_HDR, MADV_HUGEPAGE);   /* advice only */
        return pyc_mem_wrap(p, PYC_MEM_MAP, nbytes);
    }
#endif
    if (kind == PYC_MEM_LIBC && !(PYC_MEM_HUGE && nbytes >= PYC_HUGE_MIN)) {
        p = realloc(h, nbytes + PYC_MEM_HDR);
        return p == NULL ? NULL : pyc_mem_wrap(p, PYC_MEM_LIBC, nbytes);
    }
    /* from one kind to the other */
    p = pyc_malloc(nbytes);
    if (p == NULL)
        return NULL;
    memcpy(p, old, oldn < nbytes ? oldn : nbytes);
    pyc_free(old);
    return p;
}
#endif
