/*
 * reconstruct.c: single RGB(A) image -> triangle mesh with the tmnet-lite C API.
 *
 *   reconstruct MODEL.tmw IMAGE.pam OUT.obj [options]
 *
 * IMAGE is a Netpbm file: PAM (P7, TUPLTYPE RGB_ALPHA or RGB, MAXVAL 255) or PPM (P6, MAXVAL 255),
 * so this example needs no image decoder. Convert a PNG with e.g.
 *   cargo run -p tmnet-lite-capi --example png_to_pam -- in.png in.pam
 *
 * The image is framed by the library (tmnet_engine_reconstruct_framed) as the CLI and the browser
 * frame it: the silhouette from --mask, else from the alpha channel, else from the border colour;
 * the object is cropped, centred and composited onto the model's background.
 *
 * Options:
 *   --ply PATH        also write binary PLY (through tmnet_mesh_write_buffer)
 *   --stages N        stages to run (default: all the model has)
 *   --no-prune        deformation only
 *   --tau1 X --tau2 X pruning thresholds (default: the model's)
 *   --samples N       surface samples per estimate (default: the model's)
 *   --seed N          sampling seed
 *   --threads N       kernel threads (default: all cores)
 *   --isa NAME        generic | avx2 | avx512 | neon (default: best available)
 *   --from-memory     load the model through tmnet_engine_new_from_memory instead of the path
 *   --mask PATH       the object's silhouette: a grey PAM (P7, DEPTH 1) or PGM (P5), white = object,
 *                     of the image's size
 *   --fill X          the object's larger side as a fraction of the frame (default 0.7)
 *   --no-crop         keep the whole image (padded to a square) instead of cropping to the object
 *   --no-frame        hand the image to the engine as it is (no mask, crop or composite)
 *
 * Prints "key value" lines (vertices, faces, isa, timings) on stdout. Exit status 0 on success.
 * Build: see Makefile in this directory, or docs/c-api.md.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tmnet_lite.h"

/* Print the failing call, its code's message and the thread's detailed message. */
static void report(const char *what, tmnet_result r) {
    size_t n = tmnet_last_error_length();
    char *msg = malloc(n + 1);
    size_t written = 0;
    if (msg != NULL && tmnet_last_error_message(msg, n + 1, &written) == TMNET_RESULT_OK) {
        fprintf(stderr, "%s failed (%d: %s)\n  %s\n", what, (int)r, tmnet_result_message(r), msg);
    } else {
        fprintf(stderr, "%s failed (%d: %s)\n", what, (int)r, tmnet_result_message(r));
    }
    free(msg);
}

#define CHECK(call)                                                                                \
    do {                                                                                           \
        tmnet_result r_ = (call);                                                                  \
        if (r_ != TMNET_RESULT_OK) {                                                               \
            report(#call, r_);                                                                     \
            goto done;                                                                             \
        }                                                                                          \
    } while (0)

/* ---- a tiny PAM / PPM reader ------------------------------------------------------------------ */

typedef struct {
    unsigned char *data;
    size_t len;
    uint32_t width, height, channels;
} image_t;

static unsigned char *read_file(const char *path, size_t *out_len) {
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        fprintf(stderr, "cannot open %s: %s\n", path, strerror(errno));
        return NULL;
    }
    size_t cap = 1 << 16, len = 0;
    unsigned char *buf = malloc(cap);
    while (buf != NULL) {
        size_t n = fread(buf + len, 1, cap - len, f);
        len += n;
        if (len < cap) break;
        unsigned char *bigger = realloc(buf, cap * 2);
        if (bigger == NULL) {
            free(buf);
            buf = NULL;
            break;
        }
        buf = bigger;
        cap *= 2;
    }
    int bad = ferror(f);
    fclose(f);
    if (buf == NULL || bad) {
        fprintf(stderr, "cannot read %s\n", path);
        free(buf);
        return NULL;
    }
    *out_len = len;
    return buf;
}

/* Next header token of a P5 / P6 file (skips blanks and # comments); 0 on success. */
static int ppm_token(const unsigned char *b, size_t len, size_t *pos, unsigned long *out) {
    while (*pos < len && (b[*pos] == ' ' || b[*pos] == '\n' || b[*pos] == '\r' || b[*pos] == '\t' || b[*pos] == '#')) {
        if (b[*pos] == '#')
            while (*pos < len && b[*pos] != '\n') (*pos)++;
        else
            (*pos)++;
    }
    if (*pos >= len || b[*pos] < '0' || b[*pos] > '9') return -1;
    unsigned long v = 0;
    while (*pos < len && b[*pos] >= '0' && b[*pos] <= '9') {
        v = v * 10 + (unsigned long)(b[*pos] - '0');
        if (v > 1000000) return -1;
        (*pos)++;
    }
    *out = v;
    return 0;
}

/* Read an RGB(A) image (grey = 0) or a grey mask (grey = 1). */
static int read_image(const char *path, image_t *img, int grey) {
    size_t len = 0, pos = 0;
    unsigned char *b = read_file(path, &len);
    if (b == NULL) return -1;
    unsigned long w = 0, h = 0, depth = 0, maxval = 0;
    if (len > 3 && b[0] == 'P' && (b[1] == '6' || (grey && b[1] == '5'))) {
        pos = 2;
        if (ppm_token(b, len, &pos, &w) || ppm_token(b, len, &pos, &h) || ppm_token(b, len, &pos, &maxval)) goto bad;
        pos++; /* the single blank after MAXVAL */
        depth = b[1] == '6' ? 3 : 1;
    } else if (len > 3 && b[0] == 'P' && b[1] == '7' && b[2] == '\n') {
        pos = 3;
        for (;;) {
            size_t eol = pos;
            while (eol < len && b[eol] != '\n') eol++;
            if (eol >= len) goto bad;
            char line[128];
            size_t n = eol - pos < sizeof line - 1 ? eol - pos : sizeof line - 1;
            memcpy(line, b + pos, n);
            line[n] = '\0';
            pos = eol + 1;
            if (strcmp(line, "ENDHDR") == 0) break;
            sscanf(line, "WIDTH %lu", &w);
            sscanf(line, "HEIGHT %lu", &h);
            sscanf(line, "DEPTH %lu", &depth);
            sscanf(line, "MAXVAL %lu", &maxval);
        }
    } else {
        goto bad;
    }
    if (w == 0 || h == 0 || maxval != 255) goto bad;
    if (grey ? depth != 1 : depth != 3 && depth != 4) goto bad;
    size_t need = (size_t)w * h * depth;
    if (len - pos < need) goto bad;
    memmove(b, b + pos, need);
    img->data = b;
    img->len = need;
    img->width = (uint32_t)w;
    img->height = (uint32_t)h;
    img->channels = (uint32_t)depth;
    return 0;
bad:
    fprintf(stderr, grey ? "%s: not a grey PAM (P7, depth 1) or PGM (P5) file with MAXVAL 255\n"
                         : "%s: not a PAM (P7, depth 3 or 4) or PPM (P6) file with MAXVAL 255\n", path);
    free(b);
    return -1;
}

/* ---- main --------------------------------------------------------------------------------------- */

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s MODEL.tmw IMAGE.pam OUT.obj [--ply PATH] [--stages N] [--no-prune]\n"
                        "       [--tau1 X] [--tau2 X] [--samples N] [--seed N] [--threads N] [--isa NAME]\n"
                        "       [--from-memory] [--mask PATH] [--fill X] [--no-crop] [--no-frame]\n", argv[0]);
        return 2;
    }
    const char *model_path = argv[1], *image_path = argv[2], *obj_path = argv[3], *ply_path = NULL;
    const char *mask_path = NULL;
    int from_memory = 0, status = 1;
    tmnet_engine *engine = NULL;
    tmnet_mesh *mesh = NULL;
    image_t img = {0}, mask = {0};
    unsigned char *model = NULL, *ply = NULL;
    uint32_t *indices = NULL;

    tmnet_engine_options eopts;
    tmnet_reconstruct_options ropts;
    tmnet_framing_options fopts;
    CHECK(tmnet_engine_options_default(&eopts));
    CHECK(tmnet_reconstruct_options_default(&ropts));
    CHECK(tmnet_framing_options_default(&fopts));
    for (int i = 4; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--no-prune") == 0) { ropts.prune = 0; continue; }
        if (strcmp(a, "--from-memory") == 0) { from_memory = 1; continue; }
        if (strcmp(a, "--no-crop") == 0) { fopts.crop = 0; continue; }
        if (strcmp(a, "--no-frame") == 0) { fopts.frame = 0; continue; }
        if (v == NULL) { fprintf(stderr, "%s needs a value\n", a); return 2; }
        i++;
        if (strcmp(a, "--ply") == 0) ply_path = v;
        else if (strcmp(a, "--stages") == 0) ropts.stages = (uint32_t)strtoul(v, NULL, 10);
        else if (strcmp(a, "--tau1") == 0) ropts.tau1 = strtof(v, NULL);
        else if (strcmp(a, "--tau2") == 0) ropts.tau2 = strtof(v, NULL);
        else if (strcmp(a, "--samples") == 0) ropts.num_samples = (uint32_t)strtoul(v, NULL, 10);
        else if (strcmp(a, "--seed") == 0) ropts.seed = strtoull(v, NULL, 0);
        else if (strcmp(a, "--threads") == 0) eopts.threads = (uint32_t)strtoul(v, NULL, 10);
        else if (strcmp(a, "--isa") == 0) eopts.isa = v;
        else if (strcmp(a, "--mask") == 0) mask_path = v;
        else if (strcmp(a, "--fill") == 0) fopts.fill = strtof(v, NULL);
        else { fprintf(stderr, "unknown option %s\n", a); return 2; }
    }

    printf("library %s (header %s)\n", tmnet_version(), TMNET_LITE_VERSION);
    if (strcmp(tmnet_version(), TMNET_LITE_VERSION) != 0) {
        fprintf(stderr, "header and library versions differ\n");
        goto done;
    }

    /* 1. Load the model. */
    if (from_memory) {
        size_t len = 0;
        model = read_file(model_path, &len);
        if (model == NULL) goto done;
        CHECK(tmnet_engine_new_from_memory(model, len, &eopts, &engine));
        free(model); /* the engine copied the bytes */
        model = NULL;
    } else {
        CHECK(tmnet_engine_new_from_path(model_path, &eopts, &engine));
    }

    /* 2. Frame and reconstruct. */
    if (read_image(image_path, &img, 0) != 0) goto done;
    if (mask_path != NULL && read_image(mask_path, &mask, 1) != 0) goto done;
    tmnet_image image = {
        .data = img.data,
        .data_len = img.len,
        .width = img.width,
        .height = img.height,
        .stride = 0, /* tightly packed */
        .format = img.channels == 4 ? TMNET_PIXEL_FORMAT_RGBA8 : TMNET_PIXEL_FORMAT_RGB8,
    };
    CHECK(tmnet_engine_reconstruct_framed(engine, &image, mask.data, mask.len, &fopts, &ropts, &mesh));
    free(img.data);
    img.data = NULL;
    free(mask.data);
    mask.data = NULL;
    /* The mesh does not depend on the engine: release the engine early. */
    CHECK(tmnet_engine_free(engine));
    engine = NULL;

    /* 3. Read the mesh: counts, borrowed positions, copied indices. */
    size_t nv = 0, nf = 0, np = 0, ni = 0;
    const float *pos = NULL;
    CHECK(tmnet_mesh_vertex_count(mesh, &nv));
    CHECK(tmnet_mesh_face_count(mesh, &nf));
    CHECK(tmnet_mesh_positions(mesh, &pos, &np));
    if (np != 3 * nv) { fprintf(stderr, "positions: %zu floats for %zu vertices\n", np, nv); goto done; }
    indices = malloc((3 * nf > 0 ? 3 * nf : 1) * sizeof *indices);
    if (indices == NULL) goto done;
    CHECK(tmnet_mesh_copy_indices(mesh, indices, 3 * nf, &ni));
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < np; i++) {
        if (!isfinite(pos[i])) { fprintf(stderr, "position %zu is not finite\n", i); goto done; }
        if (pos[i] < lo[i % 3]) lo[i % 3] = pos[i];
        if (pos[i] > hi[i % 3]) hi[i % 3] = pos[i];
    }
    for (size_t i = 0; i < ni; i++) {
        if (indices[i] >= nv) { fprintf(stderr, "index %zu = %u is out of range\n", i, indices[i]); goto done; }
    }

    tmnet_timings t;
    tmnet_stats s;
    const char *isa = NULL;
    tmnet_mask_source source = 0;
    CHECK(tmnet_mesh_mask_source(mesh, &source));
    if (source == TMNET_MASK_SOURCE_BORDER_ESTIMATE)
        fprintf(stderr, "warning: no mask and an opaque image: the silhouette was estimated from the image border\n");
    CHECK(tmnet_mesh_timings(mesh, &t));
    CHECK(tmnet_mesh_stats(mesh, &s));
    CHECK(tmnet_mesh_isa_name(mesh, &isa));
    printf("vertices %zu\nfaces %zu\nmask_source %u\n", nv, nf, (unsigned)source);
    printf("bbox %.4f %.4f %.4f %.4f %.4f %.4f\n", lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]);
    printf("isa %s\nstages %zu\npruned1 %zu\npruned2 %zu\nrefined_vertices %zu\n", isa, s.stages, s.pruned1,
           s.pruned2, s.refined_vertices);
    printf("encoder_ms %.3f\ndeform1_ms %.3f\nsample1_ms %.3f\nestimate1_ms %.3f\nprune1_ms %.3f\n"
           "deform2_ms %.3f\nsample2_ms %.3f\nestimate2_ms %.3f\nprune2_ms %.3f\nrefine_ms %.3f\n"
           "total_ms %.3f\n",
           t.encoder_ms, t.deform1_ms, t.sample1_ms, t.estimate1_ms, t.prune1_ms, t.deform2_ms,
           t.sample2_ms, t.estimate2_ms, t.prune2_ms, t.refine_ms, t.total_ms);

    /* 4. Write OBJ to a path (atomically) and, if asked, PLY through a caller buffer. */
    CHECK(tmnet_mesh_write_file(mesh, TMNET_MESH_FORMAT_OBJ, obj_path));
    printf("wrote %s\n", obj_path);
    if (ply_path != NULL) {
        size_t size = 0, written = 0;
        CHECK(tmnet_mesh_write_size(mesh, TMNET_MESH_FORMAT_PLY, &size));
        ply = malloc(size);
        if (ply == NULL) goto done;
        CHECK(tmnet_mesh_write_buffer(mesh, TMNET_MESH_FORMAT_PLY, ply, size, &written));
        FILE *f = fopen(ply_path, "wb");
        if (f == NULL || fwrite(ply, 1, written, f) != written) {
            fprintf(stderr, "cannot write %s\n", ply_path);
            if (f != NULL) fclose(f);
            goto done;
        }
        if (fclose(f) != 0) { fprintf(stderr, "cannot write %s\n", ply_path); goto done; }
        printf("wrote %s (%zu bytes)\n", ply_path, written);
    }
    status = 0;

done:
    free(ply);
    free(indices);
    free(img.data);
    free(mask.data);
    free(model);
    tmnet_mesh_free(mesh);     /* NULL is a no-op */
    tmnet_engine_free(engine); /* NULL is a no-op */
    return status;
}
