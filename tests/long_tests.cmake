# Read by ctest after the gtest tests are discovered (tests/CMakeLists.txt adds it to the
# directory's TEST_INCLUDE_FILES). Each entry is "label|test": the test keeps its label and also
# gets `long`.
#
# A long test computes a figure over many seeds, a whole learning protocol or a least-squares fit:
# minutes of one core under a sanitizer, spent in code that shorter tests already run there. The
# asan and tsan test presets leave `long` out (CMakePresets.json); release runs every test.
# lint.long_tests fails when an entry here names no test, so the list cannot rot silently.
set(qbeam_long_tests
    "unit|Experiment.FinePresetNetworkMeetsItsTargetOnMostSeeds"
    "unit|Experiment.OnTheCalibrationSeedsTheTabularControllerHoldsTheBallAndTrialsEndSettled"
    "unit|Identification.RecoversEveryParameterOfAKnownPlantWithin10Percent"
    "unit|Identification.FindsATransportDelayAndLeavesTheLagTheServos"
    "unit|NetworkRefine.RaisesTheReturnOnTrialsItDidNotLearnFromAndIsDeterministic"
    "unit|NetworkRefine.RefinedWeightsThatScoreWorseAreNotKept"
    "unit|NetworkRefine.OffLeavesTheFittedWeights"
    "unit|Robustness.TheNetworkRefinedOnARigsModelHoldsWhereTheNominalOneMisses"
    "daemon|ControlLoop.FinePresetLearnedOnlineSettlesTheBallWithTabularAndNetwork"
    "api|IdentifyOnTheRig.TheFitRecoversTheBoardsParametersThroughTheSerialPath"
    "api|CommissionOnBoard.OnTheFakeUnoALightRigEndsHeldAndItsDaemonUsesWhatWasLearned"
    "api|CommissionFromTheApi.TheLightRigIsCommissionedAndServedAgainWithTheVerifiedController"
    "api|IdentificationApi.TheDaemonFitsItsSimulatedPlantAndKeepsTheResultAcrossARestart"
    "api|IdentificationApi.TheDaemonIdentifiesTheFakeBoardThroughTheSerialPath"
    "api|IdentificationApi.OnARigWhoseLinkageIsNotTheCalibrationsTheFitCorrectsAndAppliesIt"
    "api|Commission.AStepOneThatFailsAfterCorrectingTheCalibrationSaysSoAndHowToUndoIt"
    "cli|Cli.SeedSweepKeyFiguresOnAFixedRange"
    "cli|Cli.IdentifyWritesAProfileThatExperimentSimulatesAndARecordFitsNearlyTheSame")
# Release has no history on a fresh clone, and ctest then starts tests in the order they were
# added: the longest would start last and run alone at the end. A COST starts them first.
foreach(entry IN LISTS qbeam_long_tests)
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 label)
  list(GET parts 1 name)
  # One call per test: a call naming a test that is not built here (tsan builds no unit tests)
  # would set nothing for the others either.
  set_tests_properties("${name}" PROPERTIES LABELS "${label};long" COST 100)
endforeach()
# The serial identification records 60 s and takes its record again when the host stalled through
# it, up to three (identify_rig_test.cpp): three records and fits outlast the api tests' 120 s.
# The daemon's identification of the fake board takes its record again the same way. Both run
# alone: their figures are the fake board's thread keeping time, and beside each other (one fitting
# while the other recorded) the daemon's record came out with the lag 23 % and the linkage 10 % low
# on a machine that did not stall (2026-12-25).
set_tests_properties("IdentifyOnTheRig.TheFitRecoversTheBoardsParametersThroughTheSerialPath"
                     "IdentificationApi.TheDaemonIdentifiesTheFakeBoardThroughTheSerialPath"
                     PROPERTIES TIMEOUT 480 PROCESSORS 2)
# A record of 60 s and its fit with the linkage (72 s on a quiet machine).
set_tests_properties(
  "IdentificationApi.OnARigWhoseLinkageIsNotTheCalibrationsTheFitCorrectsAndAppliesIt"
  PROPERTIES TIMEOUT 300)
# A whole first record that corrects the calibration, then the second's 30 s of trying to bring
# the ball to the middle (103 s on a quiet machine).
set_tests_properties(
  "Commission.AStepOneThatFailsAfterCorrectingTheCalibrationSaysSoAndHowToUndoIt"
  PROPERTIES TIMEOUT 300)
# Commissioning records up to three identifications, learns (the fine preset about 25 s) and
# verifies on the board for over a minute. The fake board's runs alone, as the emulated one's
# does (tests/emulated_uno_tests.cmake): its ball is simulated in real time beside the daemon
# that holds it, and a test beside them on two cores takes time from both.
set_tests_properties(
  "CommissionOnBoard.OnTheFakeUnoALightRigEndsHeldAndItsDaemonUsesWhatWasLearned"
  "UnoCommission.AStickyRigWithABenchsFlawsEndsHeldAndItsDaemonUsesWhatWasLearned"
  "CommissionFromTheApi.TheLightRigIsCommissionedAndServedAgainWithTheVerifiedController"
  "UnoCommissionFromTheApi.TheLightRigIsCommissionedAndServedAgainWithTheVerifiedController"
  PROPERTIES TIMEOUT 900)
set_tests_properties(
  "CommissionOnBoard.OnTheFakeUnoALightRigEndsHeldAndItsDaemonUsesWhatWasLearned"
  "CommissionFromTheApi.TheLightRigIsCommissionedAndServedAgainWithTheVerifiedController"
  PROPERTIES PROCESSORS 2)
# Two commissionings from the API, each stopped in step 1, and the daemon served again after
# each: the fake board's identification begins twice, and the daemon starts three times.
set_tests_properties(
  "CommissionFromTheApi.AStopAndTheEStopEachEndItWithTheBeamLevelAndTheRigServedIdle"
  PROPERTIES TIMEOUT 300)
