// Intel Embree's C API as the peer of `aokit bench trace`, on the same ray file, in each of its
// query modes: rtcOccluded1 (one ray at a time), rtcOccluded4/8/16 (packets of consecutive rays:
// one vertex's rays share their origin, as aokit's bundles do) and rtcOccluded1M (streams of a
// vertex's rays, marked coherent), each with the scene built robust and default.
//
//   cc -O3 -march=native -fopenmp bench/embree_peer.c -lembree3 -o embree_peer
//   ./embree_peer MESH RAYS THREADS REPEAT
//
// MESH: an OBJ (v and f lines) or a binary little-endian PLY whose vertices hold only float
// properties, x y z first, and whose faces are `list uchar int` (what bench/large_mesh.py and
// `aokit bake` write). RAYS: `aokit bench rays` output (AORAYS01, u64 count, 8 f32 per ray:
// origin, direction, t_min, t_max). Prints one JSON line per mode with every run's rays per
// second and the occluded count (which must equal aokit's).
#include <embree3/rtcore.h>
#include <math.h>
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

// Embree 3's C headers declare structs without typedefs.
typedef struct RTCRay RTCRay;
typedef struct RTCRay4 RTCRay4;
typedef struct RTCRay8 RTCRay8;
typedef struct RTCRay16 RTCRay16;
typedef struct RTCIntersectContext RTCIntersectContext;

typedef struct {
  float *v;   // xyz per vertex
  uint32_t *f; // three indices per triangle
  size_t nv, nf;
} Mesh;

static void die(const char *m, const char *p) {
  fprintf(stderr, "embree_peer: %s: %s\n", p, m);
  exit(2);
}

static void push(void **a, size_t *cap, size_t n, size_t item) {
  if (n >= *cap) {
    *cap = *cap ? *cap * 2 : 1024;
    *a = realloc(*a, *cap * item);
    if (!*a) die("out of memory", "mesh");
  }
}

static Mesh read_obj(const char *path) {
  FILE *fh = fopen(path, "r");
  if (!fh) die("cannot open", path);
  Mesh m = {0};
  size_t cv = 0, cf = 0;
  char line[4096];
  while (fgets(line, sizeof line, fh)) {
    if (line[0] == 'v' && line[1] == ' ') {
      push((void **)&m.v, &cv, 3 * m.nv + 3, sizeof(float));
      sscanf(line + 2, "%f %f %f", &m.v[3 * m.nv], &m.v[3 * m.nv + 1], &m.v[3 * m.nv + 2]);
      m.nv++;
    } else if (line[0] == 'f' && line[1] == ' ') {
      long idx[64];
      int k = 0;
      for (char *t = strtok(line + 2, " \t\r\n"); t && k < 64; t = strtok(NULL, " \t\r\n"))
        idx[k++] = strtol(t, NULL, 10) - 1;
      for (int j = 1; j + 1 < k; j++) {
        push((void **)&m.f, &cf, 3 * m.nf + 3, sizeof(uint32_t));
        m.f[3 * m.nf] = idx[0];
        m.f[3 * m.nf + 1] = idx[j];
        m.f[3 * m.nf + 2] = idx[j + 1];
        m.nf++;
      }
    }
  }
  fclose(fh);
  return m;
}

static Mesh read_ply(const char *path) {
  FILE *fh = fopen(path, "rb");
  if (!fh) die("cannot open", path);
  Mesh m = {0};
  char line[1024];
  int props = 0, in_vertex = 0;
  while (fgets(line, sizeof line, fh)) {
    if (!strncmp(line, "format", 6) && !strstr(line, "binary_little_endian"))
      die("only binary_little_endian PLY is read", path);
    if (!strncmp(line, "element vertex", 14)) {
      m.nv = strtoull(line + 15, NULL, 10);
      in_vertex = 1;
    } else if (!strncmp(line, "element face", 12)) {
      m.nf = strtoull(line + 13, NULL, 10);
      in_vertex = 0;
    } else if (!strncmp(line, "property float", 14) && in_vertex) {
      props++;
    } else if (!strncmp(line, "property", 8) && in_vertex) {
      die("vertex properties other than float", path);
    } else if (!strncmp(line, "property list", 13) && !strstr(line, "uchar int")) {
      die("faces other than list uchar int", path);
    } else if (!strncmp(line, "end_header", 10)) {
      break;
    }
  }
  float *row = malloc(props * sizeof(float));
  m.v = malloc(m.nv * 3 * sizeof(float));
  m.f = malloc(m.nf * 3 * sizeof(uint32_t));
  for (size_t i = 0; i < m.nv; i++) {
    if (fread(row, sizeof(float), props, fh) != (size_t)props) die("truncated vertices", path);
    memcpy(&m.v[3 * i], row, 3 * sizeof(float));
  }
  size_t kept = 0;
  for (size_t i = 0; i < m.nf; i++) {
    unsigned char n;
    int32_t idx[256];
    if (fread(&n, 1, 1, fh) != 1 || fread(idx, 4, n, fh) != n) die("truncated faces", path);
    for (int j = 1; j + 1 < n; j++) {
      if (kept >= m.nf) {
        m.f = realloc(m.f, (kept + 1) * 2 * 3 * sizeof(uint32_t));
      }
      m.f[3 * kept] = idx[0];
      m.f[3 * kept + 1] = idx[j];
      m.f[3 * kept + 2] = idx[j + 1];
      kept++;
    }
  }
  m.nf = kept;
  free(row);
  fclose(fh);
  return m;
}

typedef struct {
  float *r; // 8 floats per ray
  size_t n;
} Rays;

static Rays read_rays(const char *path) {
  FILE *fh = fopen(path, "rb");
  if (!fh) die("cannot open", path);
  char magic[8];
  uint64_t n;
  if (fread(magic, 1, 8, fh) != 8 || memcmp(magic, "AORAYS01", 8) || fread(&n, 8, 1, fh) != 1)
    die("not an aokit ray file", path);
  Rays r = {malloc(n * 8 * sizeof(float)), n};
  if (fread(r.r, sizeof(float), 8 * n, fh) != 8 * n) die("truncated ray file", path);
  fclose(fh);
  return r;
}

// Runs of consecutive rays with one origin: a vertex's rays.
typedef struct {
  size_t start, end;
} Run;

static Run *runs_of(const Rays *r, size_t *count) {
  Run *runs = malloc(r->n * sizeof(Run));
  size_t k = 0, start = 0;
  for (size_t i = 1; i <= r->n; i++) {
    if (i == r->n || memcmp(&r->r[8 * i], &r->r[8 * start], 3 * sizeof(float))) {
      runs[k++] = (Run){start, i};
      start = i;
    }
  }
  *count = k;
  return runs;
}

static RTCScene build(RTCDevice dev, const Mesh *m, int robust) {
  RTCScene scene = rtcNewScene(dev);
  if (robust) rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
  RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
  float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                     3 * sizeof(float), m->nv);
  memcpy(v, m->v, m->nv * 3 * sizeof(float));
  uint32_t *f = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                        3 * sizeof(uint32_t), m->nf);
  memcpy(f, m->f, m->nf * 3 * sizeof(uint32_t));
  rtcCommitGeometry(g);
  rtcAttachGeometry(scene, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(scene);
  return scene;
}

static void ray1(RTCRay *ray, const float *r) {
  ray->org_x = r[0];
  ray->org_y = r[1];
  ray->org_z = r[2];
  ray->dir_x = r[3];
  ray->dir_y = r[4];
  ray->dir_z = r[5];
  ray->tnear = r[6];
  ray->tfar = r[7];
  ray->mask = 0xFFFFFFFF;
  ray->time = 0;
  ray->flags = 0;
}

enum Mode { ONE, P4, P8, P16, STREAM };
static const char *NAMES[] = {"occluded1", "occluded4", "occluded8", "occluded16", "occluded1M"};

// Packets of up to W rays of one run; a macro, as Embree's packet types differ per width.
#define PACKET(W, TYPE, CALL)                                                              \
  for (size_t a = run.start; a < run.end; a += W) {                                        \
    TYPE p;                                                                                \
    int valid[W];                                                                          \
    for (int j = 0; j < W; j++) {                                                          \
      size_t i = a + j < run.end ? a + j : a;                                              \
      const float *q = &rays->r[8 * i];                                                    \
      valid[j] = a + j < run.end ? -1 : 0;                                                 \
      p.org_x[j] = q[0];                                                                   \
      p.org_y[j] = q[1];                                                                   \
      p.org_z[j] = q[2];                                                                   \
      p.dir_x[j] = q[3];                                                                   \
      p.dir_y[j] = q[4];                                                                   \
      p.dir_z[j] = q[5];                                                                   \
      p.tnear[j] = q[6];                                                                   \
      p.tfar[j] = q[7];                                                                    \
      p.mask[j] = 0xFFFFFFFF;                                                              \
      p.time[j] = 0;                                                                       \
      p.flags[j] = 0;                                                                      \
      p.id[j] = 0;                                                                         \
    }                                                                                      \
    CALL(valid, scene, &ctx, &p);                                                          \
    for (int j = 0; j < W && a + j < run.end; j++) hits += p.tfar[j] < 0;                  \
  }

static size_t trace(RTCScene scene, const Rays *rays, const Run *runs, size_t nruns,
                    enum Mode mode) {
  size_t total = 0;
#pragma omp parallel reduction(+ : total)
  {
    RTCRay *stream = malloc(4096 * sizeof(RTCRay));
#pragma omp for schedule(dynamic, 64)
    for (size_t k = 0; k < nruns; k++) {
      Run run = runs[k];
      size_t hits = 0;
      RTCIntersectContext ctx;
      rtcInitIntersectContext(&ctx);
      if (mode == ONE) {
        for (size_t i = run.start; i < run.end; i++) {
          RTCRay ray;
          ray1(&ray, &rays->r[8 * i]);
          rtcOccluded1(scene, &ctx, &ray);
          hits += ray.tfar < 0;
        }
      } else if (mode == P4) {
        PACKET(4, RTCRay4, rtcOccluded4)
      } else if (mode == P8) {
        PACKET(8, RTCRay8, rtcOccluded8)
      } else if (mode == P16) {
        PACKET(16, RTCRay16, rtcOccluded16)
      } else {
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        for (size_t a = run.start; a < run.end; a += 4096) {
          size_t n = run.end - a < 4096 ? run.end - a : 4096;
          for (size_t j = 0; j < n; j++) ray1(&stream[j], &rays->r[8 * (a + j)]);
          rtcOccluded1M(scene, &ctx, stream, n, sizeof(RTCRay));
          for (size_t j = 0; j < n; j++) hits += stream[j].tfar < 0;
        }
      }
      total += hits;
    }
    free(stream);
  }
  return total;
}

int main(int argc, char **argv) {
  if (argc != 5) {
    fprintf(stderr, "usage: embree_peer MESH RAYS THREADS REPEAT\n");
    return 2;
  }
  const char *mesh_path = argv[1];
  size_t len = strlen(mesh_path);
  Mesh m = len > 4 && !strcmp(mesh_path + len - 4, ".ply") ? read_ply(mesh_path)
                                                            : read_obj(mesh_path);
  Rays rays = read_rays(argv[2]);
  int threads = atoi(argv[3]), repeat = atoi(argv[4]);
  omp_set_num_threads(threads);
  char config[64];
  snprintf(config, sizeof config, "threads=%d", threads);
  RTCDevice dev = rtcNewDevice(config);
  size_t nruns;
  Run *runs = runs_of(&rays, &nruns);
  for (int robust = 1; robust >= 0; robust--) {
    double t0 = omp_get_wtime();
    RTCScene scene = build(dev, &m, robust);
    double build_s = omp_get_wtime() - t0;
    for (int mode = ONE; mode <= STREAM; mode++) {
      printf("{\"peer\":\"embree %d.%d.%d\",\"mode\":\"%s\",\"robust\":%s,\"threads\":%d,"
             "\"rays\":%zu,\"triangles\":%zu,\"build_s\":%.4f,\"rays_per_s\":[",
             RTC_VERSION_MAJOR, RTC_VERSION_MINOR, RTC_VERSION_PATCH, NAMES[mode],
             robust ? "true" : "false", threads, rays.n, m.nf, build_s);
      size_t hits = 0;
      for (int r = 0; r < repeat; r++) {
        double t = omp_get_wtime();
        hits = trace(scene, &rays, runs, nruns, mode);
        printf("%s%.0f", r ? "," : "", rays.n / (omp_get_wtime() - t));
      }
      printf("],\"occluded\":%zu}\n", hits);
      fflush(stdout);
    }
    rtcReleaseScene(scene);
  }
  rtcReleaseDevice(dev);
  return 0;
}
