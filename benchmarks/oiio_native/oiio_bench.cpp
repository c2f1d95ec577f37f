// Native OpenImageIO TextureSystem timing of the texture lookups fourtex samples.
//
// Build (benchmarks/sampler_vs_oiio.py does this when g++ and libopenimageio-dev exist):
//   g++ -O2 -std=c++20 -pthread oiio_bench.cpp -o oiio_bench -lOpenImageIO -lOpenImageIO_Util
//
// Usage:
//   oiio_bench ROWS TX MODE [--threads T] [--repeats R] [--anisotropic A] [--out FILE]
//
// ROWS is written by benchmarks/sampler_vs_oiio.py (little endian):
//   char[8] "FTXROWS1"; uint32 nchannels; uint32 reserved; uint64 n;
//   float32 s[n], t[n], dsdx[n], dtdx[n], dsdy[n], dtdy[n]; uint8 ok[n]
// -- exactly the float32 arguments that fourtex.sampling.oiio_peer.sample_oiio hands
// to the Python binding (wrapped coordinates, derivatives in (s, t) units per pixel).
// Rows with ok = 0 are skipped (output 0), like the Python peer.
//
// MODE is bilinear | trilinear | aniso (MipModeNoMIP / Trilinear / Aniso, bilinear
// interpolation, periodic wrap: the options of the Python peer).
//
// Timing: each of T threads owns its own TextureSystem (shared = false, so no cache
// lock is shared), a texture handle and its per-thread info -- the fastest scalar
// path a renderer has. Every thread first makes one untimed pass over all rows (the
// tile cache is warm before any timing). Each timed repeat then hands out blocks of
// 1024 rows from an atomic counter until all rows are done. Wall time is measured
// between two barriers; CPU time is the sum of the threads' CLOCK_THREAD_CPUTIME_ID.
// Prints one JSON object on stdout; with --out, writes the results of the last
// repeat as float32 (n, nchannels).

#include <OpenImageIO/texture.h>
#include <OpenImageIO/ustring.h>
#include <OpenImageIO/oiioversion.h>

#include <algorithm>
#include <atomic>
#include <barrier>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>
#include <thread>
#include <vector>

using namespace OIIO;

namespace {

struct Rows {
    uint32_t nch = 0;
    uint64_t n = 0;
    std::vector<float> s, t, dsdx, dtdx, dsdy, dtdy;
    std::vector<uint8_t> ok;
};

[[noreturn]] void die(const std::string& msg) {
    std::fprintf(stderr, "oiio_bench: %s\n", msg.c_str());
    std::exit(2);
}

Rows read_rows(const char* path) {
    Rows r;
    FILE* f = std::fopen(path, "rb");
    if (!f) die(std::string("cannot open rows file ") + path);
    char magic[8];
    uint32_t reserved = 0;
    if (std::fread(magic, 1, 8, f) != 8 || std::memcmp(magic, "FTXROWS1", 8) != 0)
        die(std::string("not a FTXROWS1 file: ") + path);
    if (std::fread(&r.nch, 4, 1, f) != 1 || std::fread(&reserved, 4, 1, f) != 1
        || std::fread(&r.n, 8, 1, f) != 1)
        die("truncated header");
    if (r.nch < 1 || r.nch > 4) die("nchannels must be 1..4");
    for (auto* v : {&r.s, &r.t, &r.dsdx, &r.dtdx, &r.dsdy, &r.dtdy}) {
        v->resize(r.n);
        if (std::fread(v->data(), 4, r.n, f) != r.n) die("truncated rows");
    }
    r.ok.resize(r.n);
    if (std::fread(r.ok.data(), 1, r.n, f) != r.n) die("truncated ok flags");
    std::fclose(f);
    return r;
}

double thread_cpu_seconds() {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 4) die("usage: oiio_bench ROWS TX MODE [--threads T] [--repeats R] [--anisotropic A] [--out FILE]");
    const char* rows_path = argv[1];
    const std::string tx = argv[2];
    const std::string mode = argv[3];
    int threads = 1, repeats = 5, aniso = 16;
    const char* out_path = nullptr;
    for (int i = 4; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&]() -> const char* {
            if (i + 1 >= argc) die("missing value after " + a);
            return argv[++i];
        };
        if (a == "--threads") threads = std::atoi(next());
        else if (a == "--repeats") repeats = std::atoi(next());
        else if (a == "--anisotropic") aniso = std::atoi(next());
        else if (a == "--out") out_path = next();
        else die("unknown option " + a);
    }
    if (threads < 1 || repeats < 1 || aniso < 1) die("threads, repeats and anisotropic must be >= 1");

    TextureOpt::MipMode mip;
    if (mode == "bilinear") mip = TextureOpt::MipModeNoMIP;
    else if (mode == "trilinear") mip = TextureOpt::MipModeTrilinear;
    else if (mode == "aniso") mip = TextureOpt::MipModeAniso;
    else die("MODE must be bilinear, trilinear or aniso");

    const Rows rows = read_rows(rows_path);
    const int nch = int(rows.nch);
    std::vector<float> result(rows.n * nch, 0.0f);
    const uint64_t block = 1024;

    std::atomic<uint64_t> next_block{0};
    std::vector<double> cpu(threads, 0.0);
    std::vector<int> failed(threads, 0);
    std::barrier sync(threads);
    std::vector<double> wall_runs(repeats), cpu_runs(repeats);

    auto worker = [&](int id) {
        TextureSystem* ts = TextureSystem::create(/*shared=*/false);
        TextureSystem::Perthread* pt = ts->get_perthread_info();
        TextureSystem::TextureHandle* th = ts->get_texture_handle(ustring(tx), pt);
        TextureOpt opt;
        opt.swrap = TextureOpt::WrapPeriodic;
        opt.twrap = TextureOpt::WrapPeriodic;
        opt.interpmode = TextureOpt::InterpBilinear;
        opt.mipmode = mip;
        opt.anisotropic = aniso;
        float local[4];
        auto lookup = [&](uint64_t k, float* dst) {
            if (!rows.ok[k]) {
                for (int c = 0; c < nch; ++c) dst[c] = 0.0f;
                return;
            }
            if (!ts->texture(th, pt, opt, rows.s[k], rows.t[k], rows.dsdx[k], rows.dtdx[k],
                             rows.dsdy[k], rows.dtdy[k], nch, dst))
                failed[id] = 1;
        };
        // Untimed warm-up: every tile this thread's cache will need is read now.
        for (uint64_t k = 0; k < rows.n; ++k) lookup(k, local);
        for (int r = 0; r < repeats; ++r) {
            sync.arrive_and_wait();
            auto t0 = std::chrono::steady_clock::now();
            if (id == 0) next_block.store(0);
            sync.arrive_and_wait();
            double c0 = thread_cpu_seconds();
            for (;;) {
                uint64_t b = next_block.fetch_add(1);
                uint64_t a = b * block;
                if (a >= rows.n) break;
                uint64_t e = std::min<uint64_t>(a + block, rows.n);
                for (uint64_t k = a; k < e; ++k) lookup(k, &result[k * nch]);
            }
            cpu[id] = thread_cpu_seconds() - c0;
            sync.arrive_and_wait();
            if (id == 0) {
                double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
                double c = 0.0;
                for (double x : cpu) c += x;
                wall_runs[r] = wall;
                cpu_runs[r] = c;
            }
        }
        TextureSystem::destroy(ts);
    };

    std::vector<std::thread> pool;
    for (int i = 1; i < threads; ++i) pool.emplace_back(worker, i);
    worker(0);
    for (auto& p : pool) p.join();
    if (std::any_of(failed.begin(), failed.end(), [](int x) { return x != 0; }))
        die("a texture() call failed (cannot read " + tx + "?)");

    if (out_path) {
        FILE* f = std::fopen(out_path, "wb");
        if (!f || std::fwrite(result.data(), 4, result.size(), f) != result.size()) die("cannot write --out");
        std::fclose(f);
    }
    auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        size_t m = v.size() / 2;
        return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
    };
    std::printf("{\"oiio_version\": \"%s\", \"mode\": \"%s\", \"threads\": %d, \"anisotropic\": %d, "
                "\"lookups\": %llu, \"repeats\": %d, \"wall_seconds\": %.9g, \"cpu_seconds\": %.9g, "
                "\"wall_runs\": [",
                OIIO_VERSION_STRING, mode.c_str(), threads, aniso, (unsigned long long)rows.n, repeats,
                median(wall_runs), median(cpu_runs));
    for (int r = 0; r < repeats; ++r) std::printf("%s%.9g", r ? ", " : "", wall_runs[r]);
    std::printf("], \"cpu_runs\": [");
    for (int r = 0; r < repeats; ++r) std::printf("%s%.9g", r ? ", " : "", cpu_runs[r]);
    std::printf("]}\n");
    return 0;
}
