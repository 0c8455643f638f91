// Benchmark of the same law through CasADi's virtual machine (libcasadi), for comparison with
// the generated C. Hand-written. Usage: bench_vm FUNCTION.casadi STEPS REPS y xc[0] .. xc[n-1]
#include <casadi/casadi.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s FUNCTION.casadi STEPS REPS y xc...\n", argv[0]);
    return 2;
  }
  casadi::Function f = casadi::Function::load(argv[1]);
  long steps = std::strtol(argv[2], nullptr, 10);
  int reps = static_cast<int>(std::strtol(argv[3], nullptr, 10));
  double y0 = std::strtod(argv[4], nullptr);
  std::vector<double> xc0;
  for (int i = 5; i < argc; ++i) xc0.push_back(std::strtod(argv[i], nullptr));
  std::vector<std::vector<double>> out(f.n_out());
  std::vector<double*> res(f.sz_res());
  for (casadi_int i = 0; i < f.n_out(); ++i) {
    out[i].resize(f.nnz_out(i));
    res[i] = out[i].data();
  }
  std::vector<const double*> arg(f.sz_arg());
  std::vector<casadi_int> iw(f.sz_iw());
  std::vector<double> w(f.sz_w());
  int mem = f.checkout();
  std::vector<double> per;
  double sink = 0;
  for (int r = 0; r < reps; ++r) {
    std::vector<double> xc = xc0;
    double y = y0;
    auto t0 = std::chrono::steady_clock::now();
    for (long k = 0; k < steps; ++k) {
      arg[0] = &y;
      arg[1] = xc.data();
      f(arg.data(), res.data(), iw.data(), w.data(), mem);
      xc.assign(out[2].begin(), out[2].end());  // the next state, as the step does
      sink += out[1][0];
    }
    auto t1 = std::chrono::steady_clock::now();
    per.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / static_cast<double>(steps));
  }
  f.release(mem);
  std::sort(per.begin(), per.end());
  std::printf("ns_per_call_median %.3f\nsink %.6g\n", per[per.size() / 2], sink);
  return 0;
}
