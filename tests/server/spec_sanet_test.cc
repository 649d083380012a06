// The SANET spec (Ch. 6): validation (field path, value, allowed range), defaults, expansion
// order, paired instance seeds, distinct run seeds, the adapter to SanetRunConfig, canonical JSON.
#include <set>
#include <string>
#include <tuple>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "dolsim/core/random.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/sanet_adapter.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "dolsim/tasks/model.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace dolsim::spec {
namespace {

using ::testing::HasSubstr;

v1::ExperimentSpec Parse(const std::string& json) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  return spec.ok() ? *spec : v1::ExperimentSpec();
}

std::string Error(const std::string& json) {
  const absl::Status s = ValidateSpec(Parse(json));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << json;
  return std::string(s.message());
}

std::string Sanet(const std::string& body) {
  return R"({"seed": 5, "instances": 2, "sanet": {)" + body + "}}";
}

TEST(SanetValidateTest, DefaultsAreValid) {
  EXPECT_TRUE(ValidateSpec(Parse(Sanet(""))).ok());
  EXPECT_TRUE(ValidateSpec(Parse(Sanet(R"("robots": [4, 12], "helpDensities": [0, 1e-5],
      "durationS": 600, "radio": {"propagation": "LOG_DISTANCE"},
      "measurement": {"entropyMethod": "BALCH_CU"}, "filter": {"enabled": false})")))
                  .ok());
}

TEST(SanetValidateTest, FactorsNameFieldValueAndRange) {
  EXPECT_EQ(Error(Sanet(R"("robots": [4, 6])")),
            "sanet.robots[1]: 6 is not a multiple of 4 (robots / 4 start at each corner); "
            "allowed 4, 8, 12, ... up to 200");
  EXPECT_EQ(Error(Sanet(R"("robots": [0])")),
            "sanet.robots[0]: 0 is out of range; allowed [4, 200]");
  EXPECT_EQ(Error(Sanet(R"("robots": [8, 8])")), "sanet.robots[1]: 8 duplicates sanet.robots[0]");
  EXPECT_EQ(Error(Sanet(R"("helpDensities": [25e-6, -1])")),
            "sanet.helpDensities[1]: -1 is out of range; allowed [0, 1]");
  EXPECT_EQ(Error(Sanet(R"("durationS": 0)")),
            "sanet.durationS: 0 is out of range; allowed (0, 1000000]");
  EXPECT_THAT(Error(R"({"instances": 0, "sanet": {}})"),
              HasSubstr("instances: 0 is out of range; allowed [1, 100000]"));
  EXPECT_THAT(Error(R"({"instances": 100000, "sanet": {"robots": [4, 8, 12, 16]}})"),
              HasSubstr("instances: the spec expands into 1200000 runs"));
}

TEST(SanetValidateTest, OverridesNameFieldValueAndRange) {
  EXPECT_EQ(Error(Sanet(R"("radio": {"rangeM": -5})")),
            "sanet.radio.rangeM: -5 is out of range; allowed (0, 100000]");
  EXPECT_EQ(Error(Sanet(R"("network": {"a2": 11})")),
            "sanet.network.a2: 11 is out of range; allowed [0, 10]");
  EXPECT_EQ(Error(Sanet(R"("app": {"mRetr": 101})")),
            "sanet.app.mRetr: 101 is out of range; allowed [0, 100]");
  EXPECT_EQ(Error(Sanet(R"("filter": {"qMin": 1.5})")),
            "sanet.filter.qMin: 1.5 is out of range; allowed [0, 1]");
  EXPECT_EQ(Error(Sanet(R"("robot": {"maxSpeedMps": 0})")),
            "sanet.robot.maxSpeedMps: 0 is out of range; allowed [0.001, 10]");
  EXPECT_EQ(Error(Sanet(R"("scenario": {"moteGridN": 0})")),
            "sanet.scenario.moteGridN: 0 is out of range; allowed [1, 100]");
  EXPECT_EQ(Error(Sanet(R"("measurement": {"upperBoundStarts": 0})")),
            "sanet.measurement.upperBoundStarts: 0 is out of range; allowed [1, 1000]");
  EXPECT_EQ(Error(Sanet(R"("radio": {"propagation": 7})")),
            "sanet.radio.propagation: 7 is not a PropagationModel; allowed UNIT_DISK, "
            "LOG_DISTANCE");
}

TEST(SanetValidateTest, CrossFieldRulesUseEffectiveValues) {
  EXPECT_EQ(Error(Sanet(R"("filter": {"qInit": 0.001})")),
            "sanet.filter: requires qMin <= qInit <= qMax; got qMin 0.01 (default), qInit 0.001, "
            "qMax 1 (default)");
  EXPECT_EQ(Error(Sanet(R"("app": {"tauMin": 4})")),
            "sanet.app: requires tauMin <= tauInit <= tauMax; got tauMin 4, tauInit 3 (default), "
            "tauMax 10 (default)");
  EXPECT_EQ(Error(Sanet(R"("app": {"rdReachM": 20})")),
            "sanet.app: requires rdReachM <= rdApprM; got rdReachM 20, rdApprM 10 (default)");
  EXPECT_EQ(Error(Sanet(R"("radio": {"cwMin": 2000})")),
            "sanet.radio: requires cwMin <= cwMax; got cwMin 2000, cwMax 1023 (default)");
  EXPECT_EQ(Error(Sanet(R"("network": {"helloPeriodMoteS": 700})")),
            "sanet.network: requires helloPeriodMoteS <= helloTimeoutStaticS; got "
            "helloPeriodMoteS 700, helloTimeoutStaticS 600 (default)");
  EXPECT_EQ(Error(Sanet(R"("robot": {"physicsStepS": 0.5})")),
            "sanet.robot: requires physicsStepS <= controlPeriodS; got physicsStepS 0.5, "
            "controlPeriodS 0.1 (default)");
  EXPECT_THAT(Error(Sanet(R"("scenario": {"moteJitterM": 60})")),
              HasSubstr("sanet.scenario: requires moteJitterM <= areaSideM / (2 moteGridN)"));
  EXPECT_THAT(Error(Sanet(R"("measurement": {"snapshotPeriodS": 0.01})")),
              HasSubstr("sanet.measurement.snapshotPeriodS: 0.01 gives 360000 samples per run"));
}

// Every numeric field of every SANET override message has a range (CheckOverrideRanges reports
// a field without one): setting each to a huge value must name it as out of range.
TEST(SanetValidateTest, EveryOverrideFieldHasARange) {
  const google::protobuf::Descriptor& sanet = *v1::SanetSpec::descriptor();
  for (int i = 0; i < sanet.field_count(); ++i) {
    const google::protobuf::FieldDescriptor& group = *sanet.field(i);
    if (group.type() != google::protobuf::FieldDescriptor::TYPE_MESSAGE) continue;
    const google::protobuf::Descriptor& m = *group.message_type();
    for (int j = 0; j < m.field_count(); ++j) {
      const google::protobuf::FieldDescriptor& f = *m.field(j);
      if (f.cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_BOOL ||
          f.cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_ENUM) {
        continue;
      }
      const bool integer = f.cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_INT32;
      const std::string value = integer ? "2000000000" : "10000000000000";  // above every range
      const std::string json =
          Sanet("\"" + group.json_name() + "\": {\"" + f.json_name() + "\": " + value + "}");
      const std::string message = Error(json);
      EXPECT_THAT(message, HasSubstr("sanet." + group.json_name() + "." + f.json_name() + ": " +
                                     value + " is out of range"));
      EXPECT_THAT(message, ::testing::Not(HasSubstr("internal error")));
    }
  }
}

TEST(SanetExpandTest, DefaultsOrderAndPairedSeeds) {
  const v1::ExperimentSpec spec = Parse(Sanet(""));
  ASSERT_TRUE(ValidateSpec(spec).ok());
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  ASSERT_EQ(runs.size(), 3u * 3 * 2);
  std::vector<std::tuple<int, double, int>> got;
  std::set<uint64_t> run_seeds;
  for (size_t i = 0; i < runs.size(); ++i) {
    const RunPlan& r = runs[i];
    EXPECT_EQ(r.kind(), RunKind::kSanet);
    EXPECT_EQ(r.run_index, static_cast<int>(i));
    got.emplace_back(r.sanet().robots, r.sanet().help_density, r.instance);
    // Instance k's seed is shared by every group size and help density (pairing, Sec. 6.7).
    EXPECT_EQ(r.instance_seed, MixSeed({5, static_cast<uint64_t>(r.instance), kInstanceSeedTag}));
    EXPECT_EQ(r.instance_seed, runs[static_cast<size_t>(r.instance)].instance_seed);
    run_seeds.insert(r.run_seed);
  }
  EXPECT_EQ(run_seeds.size(), runs.size());  // distinct run seeds
  EXPECT_EQ(got[0], std::make_tuple(4, 12.5e-6, 0));
  EXPECT_EQ(got[1], std::make_tuple(4, 12.5e-6, 1));
  EXPECT_EQ(got[2], std::make_tuple(4, 25e-6, 0));
  EXPECT_EQ(got[6], std::make_tuple(8, 12.5e-6, 0));
  EXPECT_EQ(got[17], std::make_tuple(12, 50e-6, 1));
  EXPECT_NE(runs[0].instance_seed, runs[1].instance_seed);
  EXPECT_EQ(RunDurationS(spec), 3600);
  EXPECT_EQ(tasks::ModelFor(spec).name(), "sanet");  // the kind by the registry of models
}

TEST(SanetExpandTest, SeedsDependOnFactorValuesNotPositions) {
  const std::vector<RunPlan> a = ExpandRuns(Parse(Sanet(R"("robots": [8], "helpDensities": [25e-6])")));
  const std::vector<RunPlan> b =
      ExpandRuns(Parse(Sanet(R"("robots": [4, 8], "helpDensities": [12.5e-6, 25e-6])")));
  ASSERT_EQ(a.size(), 2u);
  ASSERT_EQ(b.size(), 8u);
  EXPECT_EQ(a[0].run_seed, b[6].run_seed);  // (8, 25e-6, k = 0)
  EXPECT_EQ(a[1].run_seed, b[7].run_seed);
  EXPECT_EQ(a[0].instance_seed, b[0].instance_seed);
  // An instances override expands the same runs for the first instances.
  const std::vector<RunPlan> one = ExpandRuns(Parse(Sanet(R"("robots": [8])")), 1);
  EXPECT_EQ(one.size(), 3u);
}

TEST(SanetAdapterTest, DefaultsAndEveryOverrideReachTheEngineConfig) {
  const v1::ExperimentSpec spec = Parse(R"({"seed": 9, "instances": 1, "sanet": {
      "robots": [8], "helpDensities": [50e-6], "durationS": 900,
      "scenario": {"areaSideM": 400, "moteGridN": 4, "moteJitterM": 3, "cornerInsetM": 1,
                   "cornerSpacingM": 1.5, "baseHelloPeriodS": 20},
      "radio": {"propagation": "LOG_DISTANCE", "rangeM": 150, "pathLossExponent": 2.5,
                "txPowerDbm": 15, "bitrateBps": 1e6, "macHeaderBytes": 30, "phyOverheadUs": 100,
                "slotUs": 10, "difsUs": 40, "cwMin": 15, "cwMax": 511, "macRetries": 3,
                "macQueueCapacity": 32, "macWaitEwmaWeight": 0.2, "propagationSpeedMps": 2e8},
      "network": {"betaDisc": 1.5, "betaRout": 2.5, "a1": 0.5, "a2": 0.8, "pheromoneGamma": 0.6,
                  "tHopS": 0.004, "hConstant": 1e5, "discoveryTimeoutS": 2,
                  "discoveryRetries": 2, "proactiveEveryPackets": 6, "proactiveBroadcastP": 0.2,
                  "helloPeriodRobotS": 25, "helloPeriodMoteS": 100, "helloTimeoutMobileS": 150,
                  "helloTimeoutStaticS": 500, "maxHops": 20, "controlPacketBytes": 40,
                  "routeInfoBytes": 6, "helloOnBaseLearned": false},
      "filter": {"enabled": false, "qMin": 0.02, "qMax": 0.9, "qInit": 0.8, "deltaQ": 0.03,
                 "gamma1PerS": 0.02, "hopThreshold": 3, "rememberEveryPacket": true},
      "app": {"betaTask": 2, "tauMin": 0.2, "tauMax": 9, "deltaTau": 0.4, "tauInit": 2,
              "taskPeriodS": 5, "temperaturePacketBytes": 32, "soundStreamBytes": 30000,
              "videoStreamBytes": 300000, "streamChunkBytes": 500, "streamChunkIntervalS": 0.1,
              "mtReqS": 20, "mRetr": 2, "rtReqS": 25, "rRetr": 4, "rtTravS": 200,
              "rdApprM": 8, "rdReachM": 3, "keepalivePeriodS": 5, "helpDestExponent": -1,
              "helpBufferLifetimeS": 90},
      "robot": {"maxSpeedMps": 0.5, "bodyRadiusM": 0.25, "bodyHeightM": 0.4, "bodyMassKg": 4,
                "wheelRadiusM": 0.05, "wheelMassKg": 0.3, "wheelMuRolling": 0.9,
                "wheelMuLateral": 0.03, "motorMaxTorqueNm": 3, "physicsStepS": 0.02,
                "controlPeriodS": 0.2},
      "measurement": {"entropyPeriodS": 30, "snapshotPeriodS": 120, "entropyMethod": "BALCH_CU",
                      "upperBoundStarts": 3, "upperBoundIterations": 100}}})");
  ASSERT_TRUE(ValidateSpec(spec).ok()) << ValidateSpec(spec);
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  ASSERT_EQ(runs.size(), 1u);
  const sanet::SanetRunConfig c = ToSanetRunConfig(spec, runs[0]);
  EXPECT_EQ(c.run_seed, runs[0].run_seed);
  EXPECT_EQ(c.instance_seed, runs[0].instance_seed);
  EXPECT_EQ(c.duration_s, 900);
  EXPECT_EQ(c.scenario.robots, 8);
  EXPECT_EQ(c.scenario.help_density_per_s, 50e-6);
  EXPECT_EQ(c.scenario.area_side_m, 400);
  EXPECT_EQ(c.scenario.mote_grid_n, 4);
  EXPECT_EQ(c.scenario.mote_jitter_m, 3);
  EXPECT_EQ(c.scenario.corner_inset_m, 1);
  EXPECT_EQ(c.scenario.corner_spacing_m, 1.5);
  EXPECT_EQ(c.scenario.base_hello_period_s, 20);
  EXPECT_EQ(c.radio.propagation, sanet::PropagationModel::kLogDistance);
  EXPECT_EQ(c.radio.range_m, 150);
  EXPECT_EQ(c.radio.path_loss_exponent, 2.5);
  EXPECT_EQ(c.radio.tx_power_dbm, 15);
  EXPECT_EQ(c.radio.bitrate_bps, 1e6);
  EXPECT_EQ(c.radio.mac_header_bytes, 30);
  EXPECT_EQ(c.radio.phy_overhead_us, 100);
  EXPECT_EQ(c.radio.slot_us, 10);
  EXPECT_EQ(c.radio.difs_us, 40);
  EXPECT_EQ(c.radio.cw_min, 15);
  EXPECT_EQ(c.radio.cw_max, 511);
  EXPECT_EQ(c.radio.mac_retries, 3);
  EXPECT_EQ(c.radio.mac_queue_capacity, 32);
  EXPECT_EQ(c.radio.mac_wait_ewma_weight, 0.2);
  EXPECT_EQ(c.radio.propagation_speed_mps, 2e8);
  EXPECT_EQ(c.network.beta_disc, 1.5);
  EXPECT_EQ(c.network.beta_rout, 2.5);
  EXPECT_EQ(c.network.a1, 0.5);
  EXPECT_EQ(c.network.a2, 0.8);
  EXPECT_EQ(c.network.pheromone_gamma, 0.6);
  EXPECT_EQ(c.network.t_hop_s, 0.004);
  EXPECT_EQ(c.network.h_constant, 1e5);
  EXPECT_EQ(c.network.discovery_timeout_s, 2);
  EXPECT_EQ(c.network.discovery_retries, 2);
  EXPECT_EQ(c.network.proactive_every_packets, 6);
  EXPECT_EQ(c.network.proactive_broadcast_p, 0.2);
  EXPECT_EQ(c.network.hello_period_robot_s, 25);
  EXPECT_EQ(c.network.hello_period_mote_s, 100);
  EXPECT_EQ(c.network.hello_timeout_mobile_s, 150);
  EXPECT_EQ(c.network.hello_timeout_static_s, 500);
  EXPECT_EQ(c.network.max_hops, 20);
  EXPECT_EQ(c.network.control_packet_bytes, 40);
  EXPECT_EQ(c.network.route_info_bytes, 6);
  EXPECT_FALSE(c.network.hello_on_base_learned);
  EXPECT_FALSE(c.filter.enabled);
  EXPECT_EQ(c.filter.q_min, 0.02);
  EXPECT_EQ(c.filter.q_max, 0.9);
  EXPECT_EQ(c.filter.q_init, 0.8);
  EXPECT_EQ(c.filter.delta_q, 0.03);
  EXPECT_EQ(c.filter.gamma1_per_s, 0.02);
  EXPECT_EQ(c.filter.hop_threshold, 3);
  EXPECT_TRUE(c.filter.remember_every_packet);
  EXPECT_EQ(c.app.beta_task, 2);
  EXPECT_EQ(c.app.tau_min, 0.2);
  EXPECT_EQ(c.app.tau_max, 9);
  EXPECT_EQ(c.app.delta_tau, 0.4);
  EXPECT_EQ(c.app.tau_init, 2);
  EXPECT_EQ(c.app.task_period_s, 5);
  EXPECT_EQ(c.app.temperature_packet_bytes, 32);
  EXPECT_EQ(c.app.sound_stream_bytes, 30000);
  EXPECT_EQ(c.app.video_stream_bytes, 300000);
  EXPECT_EQ(c.app.stream_chunk_bytes, 500);
  EXPECT_EQ(c.app.stream_chunk_interval_s, 0.1);
  EXPECT_EQ(c.app.mt_req_s, 20);
  EXPECT_EQ(c.app.m_retr, 2);
  EXPECT_EQ(c.app.rt_req_s, 25);
  EXPECT_EQ(c.app.r_retr, 4);
  EXPECT_EQ(c.app.rt_trav_s, 200);
  EXPECT_EQ(c.app.rd_appr_m, 8);
  EXPECT_EQ(c.app.rd_reach_m, 3);
  EXPECT_EQ(c.app.keepalive_period_s, 5);
  EXPECT_EQ(c.app.help_dest_exponent, -1);
  EXPECT_EQ(c.app.help_buffer_lifetime_s, 90);
  EXPECT_EQ(c.robot.max_speed_mps, 0.5);
  EXPECT_EQ(c.robot.body_radius_m, 0.25);
  EXPECT_EQ(c.robot.body_height_m, 0.4);
  EXPECT_EQ(c.robot.body_mass_kg, 4);
  EXPECT_EQ(c.robot.wheel_radius_m, 0.05);
  EXPECT_EQ(c.robot.wheel_mass_kg, 0.3);
  EXPECT_EQ(c.robot.wheel_mu_rolling, 0.9);
  EXPECT_EQ(c.robot.wheel_mu_lateral, 0.03);
  EXPECT_EQ(c.robot.motor_max_torque_nm, 3);
  EXPECT_EQ(c.robot.physics_step_s, 0.02);
  EXPECT_EQ(c.robot.control_period_s, 0.2);
  EXPECT_EQ(c.measurement.entropy_period_s, 30);
  EXPECT_EQ(c.measurement.snapshot_period_s, 120);
  EXPECT_EQ(c.measurement.entropy_method, sanet::EntropyMethod::kBalchCu);
  EXPECT_EQ(c.measurement.upper_bound_starts, 3);
  EXPECT_EQ(c.measurement.upper_bound_iterations, 100);

  // Nothing set: the engine's defaults, with the factors and seeds of the plan.
  const v1::ExperimentSpec plain = Parse(Sanet(R"("robots": [12])"));
  const std::vector<RunPlan> plans = ExpandRuns(plain);
  const sanet::SanetRunConfig d = ToSanetRunConfig(plain, plans.back());
  const sanet::SanetRunConfig defaults;
  EXPECT_EQ(d.scenario.robots, 12);
  EXPECT_EQ(d.scenario.help_density_per_s, 50e-6);
  EXPECT_EQ(d.duration_s, 3600);
  EXPECT_EQ(d.radio.range_m, defaults.radio.range_m);
  EXPECT_EQ(d.app.tau_init, defaults.app.tau_init);
  EXPECT_EQ(d.filter.enabled, defaults.filter.enabled);
  EXPECT_EQ(d.measurement.entropy_method, defaults.measurement.entropy_method);
}

TEST(SanetSpecJsonTest, CanonicalJsonReadsBackAndIsStable) {
  const v1::ExperimentSpec spec = Parse(Sanet(
      R"("helpDensities": [25e-6], "radio": {"rangeM": 140}, "filter": {"enabled": false})"));
  const std::string canonical = CanonicalSpecJson(spec);
  const v1::ExperimentSpec again = Parse(canonical);
  EXPECT_EQ(again.SerializeAsString(), spec.SerializeAsString());
  EXPECT_EQ(CanonicalSpecJson(again), canonical);  // idempotent requestId checks compare this
  EXPECT_THAT(canonical, HasSubstr(R"("filter":{"enabled":false})"));
  // An unknown SANET field is a parse error naming it.
  absl::StatusOr<v1::ExperimentSpec> bad = ParseSpecJson(Sanet(R"("radio": {"rangeMeters": 1})"));
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("rangeMeters"));
}

}  // namespace
}  // namespace dolsim::spec
