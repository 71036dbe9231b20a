// GEARS kernel: the C ABI of gears_kernel.h, and the description of the records
// (gk_records.h) that rotor/native checks its mirror against.

#include <cstddef>
#include <cstdio>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include "gears_kernel.h"
#include "run.h"

namespace {

// gk_record_fields()'s table: every record's fields as this library lays them out.
const std::vector<gk_field_info> &field_table() {
  static const std::vector<gk_field_info> table = [] {
    std::vector<gk_field_info> t;
    const char *family = "element";
#define GK_DESCRIBE_FIELD_(type, name)                                                    \
  t.push_back({record, family, code, (int32_t)sizeof(S), #name, #type,                    \
               (int32_t)offsetof(S, name), (int32_t)sizeof(S::name)});
#define GK_DESCRIBE_RECORD_(code_, NAME, name_, FIELDS) \
  {                                                      \
    using S = gk_##name_;                                \
    const char *record = #name_;                         \
    const int32_t code = code_;                          \
    GK_DESCRIBE_FIELD_(int32_t, kind)                    \
    FIELDS(GK_DESCRIBE_FIELD_)                           \
  }
    GK_ELEMENT_RECORDS(GK_DESCRIBE_RECORD_)
    family = "signal";
    GK_SIGNAL_RECORDS(GK_DESCRIBE_RECORD_)
    return t;
  }();
  return table;
}

}  // namespace

extern "C" {

#ifndef GEARS_SOURCE_HASH
#define GEARS_SOURCE_HASH ""
#endif

int32_t gk_abi_version(void) { return GK_ABI_VERSION; }
const char *gk_source_hash(void) { return GEARS_SOURCE_HASH; }
int32_t gk_spec_size(void) { return (int32_t)sizeof(gk_spec); }
int32_t gk_status_size(void) { return (int32_t)sizeof(gk_status); }

int32_t gk_record_fields(const gk_field_info **fields) {
  const std::vector<gk_field_info> &t = field_table();
  if (fields) *fields = t.data();
  return (int32_t)t.size();
}

int32_t gk_constants(const gk_constant_info **constants) {
#define GK_DESCRIBE_CONSTANT_(NAME, value) {#NAME, value},
  static const gk_constant_info table[] = {GK_CONSTANTS(GK_DESCRIBE_CONSTANT_)};
  if (constants) *constants = table;
  return (int32_t)(sizeof(table) / sizeof(table[0]));
}

void *gk_create(const gk_spec *spec, char *err, int32_t errlen) {
  std::string why;
  if (spec == nullptr || spec->abi_version != GK_ABI_VERSION) {
    why = "ABI version mismatch";
  } else {
    try {
      auto R = std::make_unique<gk::Run>();
      R->build(*spec);
      return R.release();
    } catch (const std::exception &exc) {
      why = exc.what();
    }
  }
  if (err && errlen > 0) std::snprintf(err, errlen, "%s", why.c_str());
  return nullptr;
}

int32_t gk_run(void *run, double wall_budget_s, gk_status *status) {
  gk::Run *R = static_cast<gk::Run *>(run);
  int32_t s;
  try {
    s = R->run(wall_budget_s);
  } catch (const std::exception &) {
    R->st.state = s = 3;
  }
  if (status) *status = R->st;
  return s;
}

void gk_destroy(void *run) { delete static_cast<gk::Run *>(run); }

}  // extern "C"
