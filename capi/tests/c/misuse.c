/*
 * misuse.c: the tmnet-lite C API under misuse. Every call here is wrong on purpose (NULL pointers,
 * short buffers, invalid weights bytes, bad options, freed / foreign / wrong-kind handles) and must
 * return its documented code, leave its outputs untouched, and never crash. Only misuse the API
 * documents as guarded is exercised (docs/c-api.md, "What is guarded"), so the run is clean under
 * AddressSanitizer and valgrind.
 *
 *   misuse MODEL.tmw SCRATCH_DIR
 *
 * Exit status 0 when every check passes. Built and run by scripts/test-c.sh.
 */
#include <dirent.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "tmnet_lite.h"

static int failures = 0, checks = 0;

static const char *last_error(void) {
    static char buf[4096];
    size_t n = 0;
    buf[0] = '\0';
    if (tmnet_last_error_message(buf, sizeof buf, &n) != TMNET_RESULT_OK) strcpy(buf, "(message too long)");
    return buf;
}

#define FAIL(...)                                                                                  \
    do {                                                                                           \
        failures++;                                                                                \
        fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);                                       \
        fprintf(stderr, __VA_ARGS__);                                                              \
        fprintf(stderr, "\n");                                                                     \
    } while (0)

#define CHECK_TRUE(cond)                                                                           \
    do {                                                                                           \
        checks++;                                                                                  \
        if (!(cond)) FAIL("%s", #cond);                                                            \
    } while (0)

/* `call` returns `code`; on failure the thread's last error names the function. */
#define EXPECT(code, call)                                                                         \
    do {                                                                                           \
        checks++;                                                                                  \
        tmnet_result got_ = (call);                                                                \
        if (got_ != (code)) {                                                                      \
            FAIL("%s\n  returned %d (%s), expected %d (%s)\n  last error: %s", #call, (int)got_,   \
                 tmnet_result_message(got_), (int)(code), tmnet_result_message(code), last_error()); \
        } else if ((code) != TMNET_RESULT_OK && tmnet_last_error_length() == 0) {                  \
            FAIL("%s: failed without a last-error message", #call);                               \
        } else if ((code) == TMNET_RESULT_OK && tmnet_last_error_length() != 0) {                  \
            FAIL("%s: succeeded but left a last-error message: %s", #call, last_error());          \
        }                                                                                          \
    } while (0)

/* Sentinel values: outputs must still hold them after a failed call. */
static char dummy_object;
#define SENTINEL_PTR ((void *)&dummy_object)
#define SENTINEL_SIZE ((size_t)0x5e5e5e5e)

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (f == NULL) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *b = malloc(n > 0 ? (size_t)n : 1);
    if (b != NULL && fread(b, 1, (size_t)n, f) != (size_t)n) {
        free(b);
        b = NULL;
    }
    fclose(f);
    *len = (size_t)n;
    return b;
}

/* A w x h RGBA gradient (a stand-in object on a transparent background). */
static unsigned char *make_rgba(uint32_t w, uint32_t h) {
    unsigned char *px = malloc((size_t)w * h * 4);
    for (uint32_t y = 0; y < h; y++)
        for (uint32_t x = 0; x < w; x++) {
            unsigned char *p = px + ((size_t)y * w + x) * 4;
            int inside = (x - w / 2.0) * (x - w / 2.0) + (y - h / 2.0) * (y - h / 2.0) < (w * w) / 9.0;
            p[0] = (unsigned char)(x * 255 / w);
            p[1] = (unsigned char)(y * 255 / h);
            p[2] = 128;
            p[3] = inside ? 255 : 0;
        }
    return px;
}

static int count_dir_entries(const char *dir) {
    DIR *d = opendir(dir);
    if (d == NULL) return -1;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL)
        if (strcmp(e->d_name, ".") != 0 && strcmp(e->d_name, "..") != 0) n++;
    closedir(d);
    return n;
}

/* ---- threads -------------------------------------------------------------------------------- */

typedef struct {
    const tmnet_engine *engine;
    const tmnet_image *image;
    uint64_t seed;
    size_t faces;
    tmnet_result result;
    tmnet_result misuse_result;
    size_t error_len_after_misuse;
} job_t;

static void *worker(void *arg) {
    job_t *j = arg;
    tmnet_reconstruct_options o;
    tmnet_reconstruct_options_default(&o);
    o.seed = j->seed;
    o.num_samples = 500;
    tmnet_mesh *m = NULL;
    j->result = tmnet_engine_reconstruct(j->engine, j->image, &o, &m);
    if (j->result == TMNET_RESULT_OK) tmnet_mesh_face_count(m, &j->faces);
    tmnet_mesh_free(m);
    /* A failure on this thread sets this thread's last error only. */
    j->misuse_result = tmnet_mesh_face_count(NULL, &j->faces);
    j->error_len_after_misuse = tmnet_last_error_length();
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s MODEL.tmw SCRATCH_DIR\n", argv[0]);
        return 2;
    }
    const char *model_path = argv[1], *dir = argv[2];
    size_t model_len = 0;
    unsigned char *model = read_file(model_path, &model_len);
    if (model == NULL || model_len < 128) {
        fprintf(stderr, "cannot read the model %s\n", model_path);
        return 2;
    }
    mkdir(dir, 0777);

    /* ---- version, result messages, last error ---- */
    CHECK_TRUE(strcmp(tmnet_version(), TMNET_LITE_VERSION) == 0);
    CHECK_TRUE(tmnet_last_error_length() == 0);
    const int known[] = {0, 1, 2, 3, 4, 5, 6, 100, 101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 199};
    for (size_t i = 0; i < sizeof known / sizeof known[0]; i++) {
        const char *m = tmnet_result_message(known[i]);
        CHECK_TRUE(m != NULL && m[0] != '\0' && strcmp(m, "unknown result code") != 0);
    }
    const int unknown[] = {-1, 7, 99, 114, 198, 200, 1 << 30};
    for (size_t i = 0; i < sizeof unknown / sizeof unknown[0]; i++)
        CHECK_TRUE(strcmp(tmnet_result_message(unknown[i]), "unknown result code") == 0);
    CHECK_TRUE(strcmp(tmnet_result_message(TMNET_RESULT_OK), "ok") == 0);

    /* ---- options ---- */
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_options_default(NULL));
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_reconstruct_options_default(NULL));
    {
        /* The last-error getter: exact-size rules, never changes the last error. */
        size_t len = tmnet_last_error_length();
        CHECK_TRUE(len > 0);
        char small[8];
        memset(small, 'x', sizeof small);
        size_t w = SENTINEL_SIZE;
        char *big = malloc(len + 1);
        CHECK_TRUE(tmnet_last_error_message(big, len, &w) == TMNET_RESULT_BUFFER_TOO_SMALL);
        CHECK_TRUE(tmnet_last_error_message(small, sizeof small, &w) == TMNET_RESULT_BUFFER_TOO_SMALL);
        CHECK_TRUE(small[0] == 'x' && w == SENTINEL_SIZE);
        CHECK_TRUE(tmnet_last_error_message(NULL, 100, &w) == TMNET_RESULT_NULL_ARGUMENT);
        CHECK_TRUE(tmnet_last_error_message(big, len + 1, NULL) == TMNET_RESULT_NULL_ARGUMENT);
        CHECK_TRUE(tmnet_last_error_length() == len);
        CHECK_TRUE(tmnet_last_error_message(big, len + 1, &w) == TMNET_RESULT_OK);
        CHECK_TRUE(w == len && strlen(big) == len);
        CHECK_TRUE(strncmp(big, "tmnet_reconstruct_options_default: ", 35) == 0);
        CHECK_TRUE(strstr(big, "out_options") != NULL);
        free(big);
    }
    tmnet_engine_options eo;
    tmnet_reconstruct_options ro;
    EXPECT(TMNET_RESULT_OK, tmnet_engine_options_default(&eo));
    EXPECT(TMNET_RESULT_OK, tmnet_reconstruct_options_default(&ro));
    CHECK_TRUE(eo.struct_size == sizeof eo && eo.threads == 0 && eo.isa == NULL);
    CHECK_TRUE(ro.struct_size == sizeof ro && ro.stages == 0 && ro.prune != 0 && ro.tau1 == TMNET_TAU_DEFAULT &&
               ro.tau2 == TMNET_TAU_DEFAULT && ro.num_samples == 0 && ro.seed == TMNET_DEFAULT_SEED);

    /* ---- loading: NULL, invalid bytes, bad paths, bad options ---- */
    tmnet_engine *e = SENTINEL_PTR;
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_new_from_memory(NULL, model_len, NULL, &e));
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_new_from_memory(model, model_len, NULL, NULL));
    EXPECT(TMNET_RESULT_FORMAT, tmnet_engine_new_from_memory(model, 0, NULL, &e));
    EXPECT(TMNET_RESULT_FORMAT, tmnet_engine_new_from_memory(model, 40, NULL, &e));
    CHECK_TRUE(strstr(last_error(), "header") != NULL);
    {
        unsigned char junk[256];
        for (size_t i = 0; i < sizeof junk; i++) junk[i] = (unsigned char)(i * 37 + 11);
        EXPECT(TMNET_RESULT_FORMAT, tmnet_engine_new_from_memory(junk, sizeof junk, NULL, &e));
        CHECK_TRUE(strstr(last_error(), "magic") != NULL);
    }
    unsigned char *bad = malloc(model_len);
    memcpy(bad, model, model_len);
    EXPECT(TMNET_RESULT_CHECKSUM, tmnet_engine_new_from_memory(bad, model_len / 2, NULL, &e));
    bad[model_len - 1] ^= 0x40;
    EXPECT(TMNET_RESULT_CHECKSUM, tmnet_engine_new_from_memory(bad, model_len, NULL, &e));
    memcpy(bad, model, model_len);
    bad[4] = 9; /* major version 9 */
    EXPECT(TMNET_RESULT_UNSUPPORTED_VERSION, tmnet_engine_new_from_memory(bad, model_len, NULL, &e));
    free(bad);
    {
        tmnet_engine_options o = eo;
        o.struct_size = 0; /* not initialised */
        EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_engine_new_from_memory(model, model_len, &o, &e));
        o = eo;
        o.isa = "no-such-isa";
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_new_from_memory(model, model_len, &o, &e));
        CHECK_TRUE(strstr(last_error(), "no-such-isa") != NULL);
    }
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_new_from_path(NULL, NULL, &e));
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_new_from_path(model_path, NULL, NULL));
    EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_engine_new_from_path("", NULL, &e));
    EXPECT(TMNET_RESULT_IO, tmnet_engine_new_from_path("/nonexistent/dir/model.tmw", NULL, &e));
    CHECK_TRUE(strstr(last_error(), "/nonexistent/dir/model.tmw") != NULL);
    EXPECT(TMNET_RESULT_IO, tmnet_engine_new_from_path(dir, NULL, &e));
    CHECK_TRUE(e == SENTINEL_PTR); /* never written by a failed call */

    /* A good engine (single thread so the run is quick under valgrind). */
    eo.threads = 1;
    e = NULL;
    EXPECT(TMNET_RESULT_OK, tmnet_engine_new_from_memory(model, model_len, &eo, &e));
    CHECK_TRUE(e != NULL);
    if (e == NULL) return 1;
    const char *isa = NULL;
    size_t threads = 0;
    uint32_t stages = 0;
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_isa_name(NULL, &isa));
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_isa_name(e, NULL));
    EXPECT(TMNET_RESULT_OK, tmnet_engine_isa_name(e, &isa));
    EXPECT(TMNET_RESULT_OK, tmnet_engine_threads(e, &threads));
    EXPECT(TMNET_RESULT_OK, tmnet_engine_stages(e, &stages));
    CHECK_TRUE(isa != NULL && threads == 1 && stages == 3);

    /* ---- reconstruct: NULL, bad images, bad options ---- */
    const uint32_t W = 48, H = 40;
    unsigned char *px = make_rgba(W, H);
    const tmnet_image good = {px, (size_t)W * H * 4, W, H, 0, TMNET_PIXEL_FORMAT_RGBA8};
    tmnet_image img;
    ro.num_samples = 500;
    tmnet_mesh *m = SENTINEL_PTR;
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_reconstruct(NULL, &good, &ro, &m));
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_reconstruct(e, NULL, &ro, &m));
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_reconstruct(e, &good, &ro, NULL));
    img = good;
    img.data = NULL;
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_reconstruct(e, &img, &ro, &m));
    img = good;
    img.format = 7;
    EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_engine_reconstruct(e, &img, &ro, &m));
    img = good;
    img.width = 0;
    EXPECT(TMNET_RESULT_INVALID_IMAGE, tmnet_engine_reconstruct(e, &img, &ro, &m));
    img = good;
    img.data_len -= 1; /* short buffer */
    EXPECT(TMNET_RESULT_INVALID_IMAGE, tmnet_engine_reconstruct(e, &img, &ro, &m));
    img = good;
    img.stride = W * 4 - 1; /* stride shorter than a row */
    EXPECT(TMNET_RESULT_INVALID_IMAGE, tmnet_engine_reconstruct(e, &img, &ro, &m));
    img = good;
    img.stride = W * 4 + 16; /* padded rows need a longer buffer */
    EXPECT(TMNET_RESULT_INVALID_IMAGE, tmnet_engine_reconstruct(e, &img, &ro, &m));
    img = good;
    img.format = TMNET_PIXEL_FORMAT_RGB8;
    img.width = 30000;
    img.height = 30000;
    EXPECT(TMNET_RESULT_LIMIT_EXCEEDED, tmnet_engine_reconstruct(e, &img, &ro, &m));
    {
        tmnet_reconstruct_options o = ro;
        o.struct_size = sizeof o - 1;
        EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_engine_reconstruct(e, &good, &o, &m));
        o = ro;
        o.stages = 4;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct(e, &good, &o, &m));
        o = ro;
        o.tau1 = -0.5f;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct(e, &good, &o, &m));
        o = ro;
        o.tau2 = NAN;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct(e, &good, &o, &m));
        o = ro;
        o.num_samples = 20000000;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct(e, &good, &o, &m));
        o = ro;
        o.min_samples_per_face = 5000;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct(e, &good, &o, &m));
    }
    {
        /* Framing: bad masks and framing options. */
        tmnet_framing_options f;
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_framing_options_default(NULL));
        EXPECT(TMNET_RESULT_OK, tmnet_framing_options_default(&f));
        unsigned char *mask = calloc((size_t)W * H, 1);
        EXPECT(TMNET_RESULT_INVALID_MASK, tmnet_engine_reconstruct_framed(e, &good, mask, (size_t)W * H, &f, &ro, &m));
        mask[(H / 2) * W + W / 2] = 255;
        EXPECT(TMNET_RESULT_INVALID_MASK, tmnet_engine_reconstruct_framed(e, &good, mask, (size_t)W * H - 1, &f, &ro, &m));
        tmnet_framing_options g = f;
        g.struct_size = 1;
        EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_engine_reconstruct_framed(e, &good, mask, (size_t)W * H, &g, &ro, &m));
        g = f;
        g.fill = 2.0f;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct_framed(e, &good, mask, (size_t)W * H, &g, &ro, &m));
        g = f;
        g.frame = 0;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct_framed(e, &good, mask, (size_t)W * H, &g, &ro, &m));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_reconstruct_framed(e, &good, mask, (size_t)W * H, &f, &ro, NULL));
        tmnet_mesh *fm = NULL;
        tmnet_mask_source source = 99;
        EXPECT(TMNET_RESULT_OK, tmnet_engine_reconstruct_framed(e, &good, mask, (size_t)W * H, NULL, &ro, &fm));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_mask_source(fm, NULL));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_mask_source(NULL, &source));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_mask_source(fm, &source));
        CHECK_TRUE(source == TMNET_MASK_SOURCE_GIVEN);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_free(fm));
        EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_mesh_mask_source(fm, &source));
        free(mask);
    }
    {
        /* A box prompt: malformed boxes and strokes, small buffers; then a good one. */
        const tmnet_box bad[] = {
            {NAN, 0.0f, 10.0f, 10.0f}, {0.0f, 0.0f, INFINITY, 10.0f}, {5.0f, 5.0f, 0.0f, 10.0f},
            {5.0f, 5.0f, -4.0f, 10.0f}, {(float)W + 1.0f, 0.0f, 10.0f, 10.0f}, {-50.0f, 0.0f, 10.0f, 10.0f},
        };
        const tmnet_box box = {W / 4.0f, H / 4.0f, W / 2.0f, H / 2.0f};
        unsigned char *mask = malloc((size_t)W * H);
        unsigned char *strokes = calloc((size_t)W * H, 1);
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
            EXPECT(TMNET_RESULT_INVALID_PROMPT, tmnet_segment_box(&good, &bad[i], NULL, 0, mask, (size_t)W * H));
            EXPECT(TMNET_RESULT_INVALID_PROMPT, tmnet_engine_reconstruct_box(e, &good, &bad[i], NULL, 0, NULL, &ro, &m));
        }
        EXPECT(TMNET_RESULT_INVALID_PROMPT, tmnet_segment_box(&good, &box, strokes, (size_t)W * H - 1, mask, (size_t)W * H));
        strokes[7] = 9;
        EXPECT(TMNET_RESULT_INVALID_PROMPT, tmnet_engine_reconstruct_box(e, &good, &box, strokes, (size_t)W * H, NULL, &ro, &m));
        strokes[7] = TMNET_STROKE_OBJECT;
        EXPECT(TMNET_RESULT_BUFFER_TOO_SMALL, tmnet_segment_box(&good, &box, NULL, 0, mask, (size_t)W * H - 1));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_segment_box(&good, NULL, NULL, 0, mask, (size_t)W * H));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_segment_box(&good, &box, NULL, 0, NULL, (size_t)W * H));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_engine_reconstruct_box(e, &good, NULL, NULL, 0, NULL, &ro, &m));
        tmnet_framing_options raw;
        EXPECT(TMNET_RESULT_OK, tmnet_framing_options_default(&raw));
        raw.frame = 0;
        EXPECT(TMNET_RESULT_INVALID_OPTIONS, tmnet_engine_reconstruct_box(e, &good, &box, NULL, 0, &raw, &ro, &m));
        EXPECT(TMNET_RESULT_OK, tmnet_segment_box(&good, &box, strokes, (size_t)W * H, mask, (size_t)W * H));
        CHECK_TRUE(mask[7] >= 128); /* the object stroke holds, even outside the box */
        tmnet_mesh *bm = NULL;
        tmnet_mask_source source = 99;
        EXPECT(TMNET_RESULT_OK, tmnet_engine_reconstruct_box(e, &good, &box, strokes, (size_t)W * H, NULL, &ro, &bm));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_mask_source(bm, &source));
        CHECK_TRUE(source == TMNET_MASK_SOURCE_BOX);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_free(bm));
        free(strokes);
        free(mask);
    }
    CHECK_TRUE(m == SENTINEL_PTR);

    /* RGB with padded rows, NULL options (= defaults), then the mesh used below. */
    {
        const size_t stride = W * 3 + 5;
        unsigned char *rgb = calloc(stride * H, 1);
        for (uint32_t y = 0; y < H; y++)
            for (uint32_t x = 0; x < W; x++) memcpy(rgb + y * stride + x * 3, px + ((size_t)y * W + x) * 4, 3);
        tmnet_image ri = {rgb, stride * H, W, H, stride, TMNET_PIXEL_FORMAT_RGB8};
        tmnet_mesh *rm = NULL;
        EXPECT(TMNET_RESULT_OK, tmnet_engine_reconstruct(e, &ri, NULL, &rm));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_free(rm));
        free(rgb);
    }
    m = NULL;
    EXPECT(TMNET_RESULT_OK, tmnet_engine_reconstruct(e, &good, &ro, &m));
    if (m == NULL) return 1;

    /* ---- mesh: NULL, short buffers, bad formats ---- */
    size_t nv = 0, nf = 0, w = SENTINEL_SIZE;
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_vertex_count(NULL, &nv));
    EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_vertex_count(m, NULL));
    EXPECT(TMNET_RESULT_OK, tmnet_mesh_vertex_count(m, &nv));
    EXPECT(TMNET_RESULT_OK, tmnet_mesh_face_count(m, &nf));
    CHECK_TRUE(nv > 0 && nf > 0);
    {
        const float *p = SENTINEL_PTR;
        size_t n = SENTINEL_SIZE;
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_positions(m, NULL, &n));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_positions(m, &p, NULL));
        CHECK_TRUE(p == SENTINEL_PTR && n == SENTINEL_SIZE);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_positions(m, &p, &n));
        CHECK_TRUE(n == 3 * nv);

        float *buf = malloc(3 * nv * sizeof *buf);
        memset(buf, 0xAB, 3 * nv * sizeof *buf);
        unsigned char first = ((unsigned char *)buf)[0];
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_copy_positions(m, NULL, 3 * nv, &w));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_copy_positions(m, buf, 3 * nv, NULL));
        EXPECT(TMNET_RESULT_BUFFER_TOO_SMALL, tmnet_mesh_copy_positions(m, buf, 3 * nv - 1, &w));
        CHECK_TRUE(((unsigned char *)buf)[0] == first && w == SENTINEL_SIZE);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_copy_positions(m, buf, 3 * nv, &w));
        CHECK_TRUE(w == 3 * nv && memcmp(buf, p, w * sizeof *buf) == 0);
        free(buf);

        const uint32_t *ip = NULL;
        size_t ni = 0;
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_indices(m, &ip, &ni));
        CHECK_TRUE(ni == 3 * nf);
        uint32_t *ib = malloc(3 * nf * sizeof *ib);
        w = SENTINEL_SIZE;
        EXPECT(TMNET_RESULT_BUFFER_TOO_SMALL, tmnet_mesh_copy_indices(m, ib, 0, &w));
        CHECK_TRUE(w == SENTINEL_SIZE);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_copy_indices(m, ib, 3 * nf, &w));
        CHECK_TRUE(w == 3 * nf && memcmp(ib, ip, w * sizeof *ib) == 0);
        for (size_t i = 0; i < ni; i++)
            if (ib[i] >= nv) { FAIL("index %zu out of range", i); break; }
        free(ib);
    }
    {
        tmnet_timings t;
        tmnet_stats s;
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_timings(m, NULL));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_stats(m, NULL));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_isa_name(m, NULL));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_timings(m, &t));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_stats(m, &s));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_isa_name(m, &isa));
        CHECK_TRUE(t.total_ms >= 0 && s.stages == 3 && strlen(isa) > 0);
    }
    {
        size_t size = SENTINEL_SIZE;
        EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_mesh_write_size(m, 9, &size));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_write_size(m, TMNET_MESH_FORMAT_OBJ, NULL));
        CHECK_TRUE(size == SENTINEL_SIZE);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_write_size(m, TMNET_MESH_FORMAT_OBJ, &size));
        unsigned char *obj = malloc(size);
        memset(obj, 0xCD, size);
        w = SENTINEL_SIZE;
        EXPECT(TMNET_RESULT_BUFFER_TOO_SMALL, tmnet_mesh_write_buffer(m, TMNET_MESH_FORMAT_OBJ, obj, size - 1, &w));
        CHECK_TRUE(obj[0] == 0xCD && w == SENTINEL_SIZE);
        EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_mesh_write_buffer(m, 3, obj, size, &w));
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_write_buffer(m, TMNET_MESH_FORMAT_OBJ, NULL, size, &w));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_write_buffer(m, TMNET_MESH_FORMAT_OBJ, obj, size, &w));
        CHECK_TRUE(w == size && memcmp(obj, "# tmnet-lite", 12) == 0);

        /* write_file: the file equals the buffer; failures leave no temporary files. */
        char path[4096], missing[4096], subdir[4096];
        snprintf(path, sizeof path, "%s/mesh.obj", dir);
        snprintf(missing, sizeof missing, "%s/no-such-dir/mesh.obj", dir);
        snprintf(subdir, sizeof subdir, "%s/a-directory", dir);
        remove(path);
        mkdir(subdir, 0777);
        int before = count_dir_entries(dir);
        CHECK_TRUE(before >= 1);
        EXPECT(TMNET_RESULT_NULL_ARGUMENT, tmnet_mesh_write_file(m, TMNET_MESH_FORMAT_OBJ, NULL));
        EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_mesh_write_file(m, TMNET_MESH_FORMAT_OBJ, ""));
        EXPECT(TMNET_RESULT_INVALID_ARGUMENT, tmnet_mesh_write_file(m, 42, path));
        EXPECT(TMNET_RESULT_IO, tmnet_mesh_write_file(m, TMNET_MESH_FORMAT_OBJ, missing));
        CHECK_TRUE(strstr(last_error(), "no-such-dir") != NULL);
        EXPECT(TMNET_RESULT_IO, tmnet_mesh_write_file(m, TMNET_MESH_FORMAT_OBJ, subdir)); /* a directory */
        CHECK_TRUE(count_dir_entries(dir) == before);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_write_file(m, TMNET_MESH_FORMAT_OBJ, path));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_write_file(m, TMNET_MESH_FORMAT_OBJ, path)); /* replaces it */
        CHECK_TRUE(count_dir_entries(dir) == before + 1);
        size_t flen = 0;
        unsigned char *file = read_file(path, &flen);
        CHECK_TRUE(file != NULL && flen == size && memcmp(file, obj, size) == 0);
        free(file);
        free(obj);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_write_size(m, TMNET_MESH_FORMAT_PLY, &size));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_write_size(m, TMNET_MESH_FORMAT_PLY_ASCII, &size));
    }

    /* ---- threads: one engine, two threads at once; last errors are per thread ---- */
    {
        job_t jobs[2] = {{e, &good, 1, 0, 0, 0, 0}, {e, &good, 2, 0, 0, 0, 0}};
        pthread_t th[2];
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_face_count(m, &nf)); /* main's last error is empty */
        for (int i = 0; i < 2; i++) pthread_create(&th[i], NULL, worker, &jobs[i]);
        for (int i = 0; i < 2; i++) pthread_join(th[i], NULL);
        for (int i = 0; i < 2; i++) {
            CHECK_TRUE(jobs[i].result == TMNET_RESULT_OK && jobs[i].faces > 0);
            CHECK_TRUE(jobs[i].misuse_result == TMNET_RESULT_NULL_ARGUMENT && jobs[i].error_len_after_misuse > 0);
        }
        CHECK_TRUE(tmnet_last_error_length() == 0);
        /* Same seed on one thread gives the same mesh. */
        tmnet_reconstruct_options o = ro;
        o.seed = 1;
        tmnet_mesh *again = NULL;
        size_t faces = 0;
        EXPECT(TMNET_RESULT_OK, tmnet_engine_reconstruct(e, &good, &o, &again));
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_face_count(again, &faces));
        CHECK_TRUE(faces == jobs[0].faces);
        EXPECT(TMNET_RESULT_OK, tmnet_mesh_free(again));
    }

    /* ---- guarded handle misuse: wrong kind, foreign, freed, double free ---- */
    int on_stack = 0;
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_mesh_vertex_count((const tmnet_mesh *)e, &nv));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_mesh_free((tmnet_mesh *)e));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_engine_free((tmnet_engine *)m));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_engine_threads((const tmnet_engine *)&on_stack, &threads));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_engine_free((tmnet_engine *)&on_stack));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_mesh_free((tmnet_mesh *)px));
    EXPECT(TMNET_RESULT_OK, tmnet_engine_threads(e, &threads)); /* both still live */
    EXPECT(TMNET_RESULT_OK, tmnet_mesh_vertex_count(m, &nv));

    EXPECT(TMNET_RESULT_OK, tmnet_engine_free(e));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_engine_free(e)); /* double free */
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_engine_reconstruct(e, &good, &ro, &m)); /* use after free */
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_engine_isa_name(e, &isa));
    EXPECT(TMNET_RESULT_OK, tmnet_mesh_vertex_count(m, &nv)); /* a mesh outlives its engine */
    EXPECT(TMNET_RESULT_OK, tmnet_mesh_free(m));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_mesh_free(m));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_mesh_vertex_count(m, &nv));
    EXPECT(TMNET_RESULT_INVALID_HANDLE, tmnet_mesh_write_file(m, TMNET_MESH_FORMAT_OBJ, "never-written.obj"));
    EXPECT(TMNET_RESULT_OK, tmnet_engine_free(NULL));
    EXPECT(TMNET_RESULT_OK, tmnet_mesh_free(NULL));

    free(px);
    free(model);
    printf("misuse: %d checks, %d failures\n", checks, failures);
    return failures == 0 ? 0 : 1;
}
