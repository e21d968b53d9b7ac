// Requests per second and latency of qbeamd's API beside a bare cpp-httplib server built in the
// same tree, under the same load from the same client: keep-alive clients in threads, each
// sending GETs back to back for a fixed time.
//   api_throughput --qbeamd PATH [--seconds 10] [--clients 4]
//   api_throughput --bare-server STATUS_FILE Q_FILE   (internal: the bare server, on any port)
#include <httplib.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string slurp(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

/// The bare server: the same library, the same pool size and timeouts, fixed bodies.
int bare_server(const std::string& status_file, const std::string& q_file) {
  const std::string status = slurp(status_file);
  const std::string q = slurp(q_file);
  httplib::Server server;
  server.new_task_queue = [] { return new httplib::ThreadPool(12); };  // NOLINT: httplib owns it
  server.set_read_timeout(5, 0);
  server.set_write_timeout(5, 0);
  server.set_keep_alive_timeout(5);
  server.set_tcp_nodelay(true);
  server.Get("/api/v1/status", [&](const httplib::Request&, httplib::Response& res) {
    res.set_content(status, "application/json");
  });
  server.Get("/api/v1/q", [&](const httplib::Request&, httplib::Response& res) {
    res.set_content(q, "application/json");
  });
  const int port = server.bind_to_any_port("127.0.0.1");
  std::cout << "PORT " << port << std::endl;  // NOLINT: flushed for the parent
  server.listen_after_bind();
  return 0;
}

struct Result {
  double requests_per_s = 0;
  double p50_us = 0;
  double p99_us = 0;
  long failed = 0;
};

Result load(int port, const std::string& path, int clients, double seconds) {
  std::vector<std::vector<double>> latencies(static_cast<std::size_t>(clients));
  std::atomic<long> failed{0};
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  std::vector<std::thread> threads;
  for (int i = 0; i < clients; ++i) {
    threads.emplace_back([&, i] {
      httplib::Client client("127.0.0.1", port);
      client.set_keep_alive(true);
      client.set_tcp_nodelay(true);
      auto& mine = latencies[static_cast<std::size_t>(i)];
      mine.reserve(200000);
      while (Clock::now() < until) {
        const auto start = Clock::now();
        auto res = client.Get(path);
        const auto end = Clock::now();
        if (!res || res->status != 200) {
          ++failed;
          continue;
        }
        mine.push_back(std::chrono::duration<double, std::micro>(end - start).count());
      }
    });
  }
  for (auto& t : threads) {
    t.join();
  }
  std::vector<double> all;
  for (const auto& l : latencies) {
    all.insert(all.end(), l.begin(), l.end());
  }
  std::sort(all.begin(), all.end());
  Result r;
  r.failed = failed.load();
  if (!all.empty()) {
    r.requests_per_s = static_cast<double>(all.size()) / seconds;
    r.p50_us = all[all.size() / 2];
    r.p99_us = all[std::min(all.size() - 1, all.size() * 99 / 100)];
  }
  return r;
}

/// Starts `argv` with stdout to a pipe; returns the pid and the read end.
pid_t spawn(const std::vector<std::string>& args, int& out_fd, const std::string& err_file) {
  int fds[2];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
  if (pipe(fds) != 0) {
    return -1;
  }
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(fds[1], 1);
    close(fds[0]);
    if (freopen(err_file.c_str(), "w", stderr) == nullptr) {
      _exit(126);
    }
    std::vector<char*> argv;
    for (const auto& a : args) {
      argv.push_back(const_cast<char*>(a.c_str()));  // NOLINT
    }
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(fds[1]);
  out_fd = fds[0];
  return pid;
}

int port_from_log(const std::string& file) {
  const std::string marker = "API and dashboard on http://127.0.0.1:";
  for (int i = 0; i < 500; ++i) {
    const std::string log = slurp(file);
    const auto at = log.find(marker);
    if (at != std::string::npos) {
      return std::stoi(log.substr(at + marker.size()));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv, argv + argc);
  if (args.size() == 4 && args[1] == "--bare-server") {
    return bare_server(args[2], args[3]);
  }
  std::string qbeamd;
  double seconds = 10;
  int clients = 4;
  for (std::size_t i = 1; i + 1 < args.size(); i += 2) {
    if (args[i] == "--qbeamd") {
      qbeamd = args[i + 1];
    } else if (args[i] == "--seconds") {
      seconds = std::stod(args[i + 1]);
    } else if (args[i] == "--clients") {
      clients = std::stoi(args[i + 1]);
    }
  }
  if (qbeamd.empty()) {
    std::cerr << "usage: api_throughput --qbeamd PATH [--seconds 10] [--clients 4]\n";
    return 2;
  }
  const fs::path dir = fs::temp_directory_path() / ("qbeam_api_bench_" + std::to_string(getpid()));
  fs::create_directories(dir);
  int daemon_out = -1;
  const pid_t daemon =
      spawn({qbeamd, "serve", "--http", "127.0.0.1:0", "--state-dir", (dir / "state").string(),
             "--set", "serve.start_mode=pid", "--set", "learn.period_s=0.01"},
            daemon_out, (dir / "qbeamd.log").string());
  const int daemon_port = port_from_log((dir / "qbeamd.log").string());
  if (daemon_port < 0) {
    std::cerr << "qbeamd did not come up: " << slurp(dir / "qbeamd.log");
    return 1;
  }
  // The bare server answers with what qbeamd answers, byte for byte the same size.
  {
    httplib::Client client("127.0.0.1", daemon_port);
    std::ofstream(dir / "status.json") << client.Get("/api/v1/status")->body;
    std::ofstream(dir / "q.json") << client.Get("/api/v1/q")->body;
  }
  int bare_out = -1;
  const pid_t bare =
      spawn({args[0], "--bare-server", (dir / "status.json").string(), (dir / "q.json").string()},
            bare_out, (dir / "bare.log").string());
  std::string line;
  char c = 0;
  while (read(bare_out, &c, 1) == 1 && c != '\n') {
    line += c;
  }
  const int bare_port = std::stoi(line.substr(5));

  std::cout
      << "| route | server | requests/s | p50 µs | p99 µs | failed |\n|---|---|---|---|---|---|\n";
  std::vector<std::string> ratios;
  for (const std::string path : {"/api/v1/status", "/api/v1/q"}) {
    const Result bare_result = load(bare_port, path, clients, seconds);
    const Result ours = load(daemon_port, path, clients, seconds);
    for (const auto& [name, r] : {std::pair{"bare cpp-httplib", bare_result}, {"qbeamd", ours}}) {
      std::printf("| GET %s | %s | %.0f | %.0f | %.0f | %ld |\n", path.c_str(), name,
                  r.requests_per_s, r.p50_us, r.p99_us, r.failed);
    }
    std::ostringstream ratio;
    ratio.precision(2);
    ratio << std::fixed << "| GET " << path << " | "
          << ours.requests_per_s / std::max(bare_result.requests_per_s, 1.0) << " | "
          << ours.p99_us / std::max(bare_result.p99_us, 1.0) << " |";
    ratios.push_back(ratio.str());
  }
  std::cout << "\n| route | throughput qbeamd/bare (target ≥ 0.9) | p99 qbeamd/bare (target ≤ 1.1) "
               "|\n|---|---|---|\n";
  for (const auto& r : ratios) {
    std::cout << r << "\n";
  }
  {
    httplib::Client client("127.0.0.1", daemon_port);
    auto status = client.Get("/api/v1/status");
    const auto at = status->body.find("\"overruns\":");
    std::cout << "\nqbeamd loop during the load (10 ms period): "
              << status->body.substr(at, status->body.find(',', at) - at) << "\n";
  }
  kill(bare, SIGTERM);
  kill(daemon, SIGTERM);
  waitpid(bare, nullptr, 0);
  waitpid(daemon, nullptr, 0);
  fs::remove_all(dir);
  return 0;
}
