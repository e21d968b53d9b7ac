// libFuzzer: an uploaded Q table (PUT /api/v1/q, q.json at start).
#include <cstddef>
#include <cstdint>
#include <string>

#include "qbeam/api/json_codec.hpp"
#include "qbeam/api/rest_server.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NOLINT
  // The paper's grid, which PUT /q also checks a document's grid fields and period against.
  static const qbeam::ExperimentConfig config = [] {
    qbeam::ExperimentConfig c;
    (void)qbeam::apply_preset(c, "paper");
    return c;
  }();
  static const qbeam::LearningSpace space(config.learn, config.plant.beam_length_m);
  try {
    const nlohmann::json j = qbeam::api::parse_json_body(text, 32);
    Eigen::MatrixXd q;
    Eigen::MatrixXi visits;
    const auto error = qbeam::api::q_table_from_json(j, 5, 10, q, visits);
    if (!error && (q.rows() != 5 || q.cols() != 10 || visits.rows() != 5 || !q.allFinite() ||
                   (visits.array() < 0).any())) {
      __builtin_trap();
    }
    (void)qbeam::api::q_grid_mismatch(j, space, config.learn);  // a sentence, never a throw
  } catch (const qbeam::api::ApiError&) {
  }
  return 0;
}
