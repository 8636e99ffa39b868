<?xml version="1.0" encoding="utf-8" standalone="no"?>
<!--This file represents the results of running a test suite-->
<test-results name="/work/wt-unity/target/csharp-ho/VrParity.Tests.dll" total="76" errors="0" failures="0" not-run="5" inconclusive="0" ignored="5" skipped="0" invalid="0" date="2026-12-16" time="18:35:36">
  <environment nunit-version="2.6.4.0" clr-version="4.0.30319.42000" os-version="Unix 6.18.44.2771" platform="Unix" cwd="/work/wt-unity" machine-name="vm" user="root" user-domain="vm" />
  <culture-info current-culture="" current-uiculture="" />
  <test-suite type="Assembly" name="/work/wt-unity/target/csharp-ho/VrParity.Tests.dll" executed="True" result="Success" success="True" time="6.325" asserts="0">
    <results>
      <test-suite type="Namespace" name="VrParity" executed="True" result="Success" success="True" time="6.321" asserts="0">
        <results>
          <test-suite type="Namespace" name="Tests" executed="True" result="Success" success="True" time="6.321" asserts="0">
            <results>
              <test-suite type="TestFixture" name="AllocationTests" executed="True" result="Success" success="True" time="0.070" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.AllocationTests.FeedingObservationsWhileCollectingAllocatesNothing" executed="True" result="Success" success="True" time="0.046" asserts="2" />
                  <test-case name="VrParity.Tests.AllocationTests.FeedingVrPosesReadingTheTransformAndPollingAllocateNothing" executed="True" result="Success" success="True" time="0.002" asserts="2" />
                  <test-case name="VrParity.Tests.AllocationTests.TheCounterSeesASingleSmallAllocation" executed="True" result="Success" success="True" time="0.001" asserts="1" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="ApiTests" executed="True" result="Success" success="True" time="0.210" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.ApiTests.DictionaryNamesMapToTheHeaderValues" executed="True" result="Success" success="True" time="0.029" asserts="8" />
                  <test-case name="VrParity.Tests.ApiTests.FrameErrorsAreNamed" executed="True" result="Success" success="True" time="0.023" asserts="12" />
                  <test-case name="VrParity.Tests.ApiTests.JsonParsesNestedValuesAndNamesTheLineOfAnError" executed="True" result="Success" success="True" time="0.015" asserts="9" />
                  <test-case name="VrParity.Tests.ApiTests.LinePixelsRunFromEndToEndWithoutGaps" executed="True" result="Success" success="True" time="0.003" asserts="60" />
                  <test-case name="VrParity.Tests.ApiTests.PngRejectsWhatItCannotRead" executed="True" result="Success" success="True" time="0.016" asserts="4" />
                  <test-case name="VrParity.Tests.ApiTests.PngRoundTripsGreyRgbAndRgba" executed="True" result="Success" success="True" time="0.008" asserts="12" />
                  <test-case name="VrParity.Tests.ApiTests.QualityWordsThePluginsWarningFlagsOnly" executed="True" result="Success" success="True" time="0.016" asserts="13" />
                  <test-case name="VrParity.Tests.ApiTests.RecordedSessionErrorsNameTheFileAndLine" executed="True" result="Success" success="True" time="0.090" asserts="7" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="CalibratorTests" executed="True" result="Success" success="True" time="0.065" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.CalibratorTests.AFrameOfAnotherAspectIsSkippedAndReportedOnceWithWhatToDo" executed="True" result="Success" success="True" time="0.001" asserts="8" />
                  <test-case name="VrParity.Tests.CalibratorTests.AFrameOfTheSameAspectScalesTheIntrinsicsAndIsReportedOnce" executed="True" result="Success" success="True" time="0.001" asserts="311" />
                  <test-case name="VrParity.Tests.CalibratorTests.AMissingLibraryBecomesOneMessageNamingTheFileAndWhatItNeeds" executed="True" result="Success" success="True" time="0.002" asserts="8" />
                  <test-case name="VrParity.Tests.CalibratorTests.ANewContextsFirstTransformIsAppliedAfterTheGenerationIsReset" executed="True" result="Success" success="True" time="0.001" asserts="9" />
                  <test-case name="VrParity.Tests.CalibratorTests.ATrackingOriginChangeMakesAResultStaleOnceUntilTheNextCalibration" executed="True" result="Success" success="True" time="0.000" asserts="8" />
                  <test-case name="VrParity.Tests.CalibratorTests.CameraLatencyReachesThePluginForEveryLiveSource" executed="True" result="Success" success="True" time="0.001" asserts="7" />
                  <test-case name="VrParity.Tests.CalibratorTests.EveryHeaderDictionaryIsInTheTableWithoutReflection" executed="True" result="Success" success="True" time="0.011" asserts="23" />
                  <test-case name="VrParity.Tests.CalibratorTests.MethodIsANamedEnumOfTheHeaderValues" executed="True" result="Success" success="True" time="0.000" asserts="5" />
                  <test-case name="VrParity.Tests.CalibratorTests.MissingReferencesAndSourceSettingsAreNamed" executed="True" result="Success" success="True" time="0.001" asserts="8" />
                  <test-case name="VrParity.Tests.CalibratorTests.TheInspectorShowsOnlyTheFieldsOfTheChosenSource" executed="True" result="Success" success="True" time="0.001" asserts="17" />
                  <test-case name="VrParity.Tests.CalibratorTests.ThePreviewFlipsTopDownFramesAndOutlinesDetections" executed="True" result="Success" success="True" time="0.023" asserts="6" />
                  <test-case name="VrParity.Tests.CalibratorTests.ThePreviewIsRedrawnOnlyForANewFrameOrNewDetections" executed="True" result="Success" success="True" time="0.000" asserts="5" />
                  <test-case name="VrParity.Tests.CalibratorTests.ThePreviewIsSampledDownToAnInspectorsWidth" executed="True" result="Success" success="True" time="0.001" asserts="4" />
                  <test-case name="VrParity.Tests.CalibratorTests.TheRigIsTheXROriginNotItsCameraOffset" executed="True" result="Success" success="True" time="0.004" asserts="11" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="ContextTests" executed="True" result="Success" success="True" time="0.020" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.ContextTests.CalibrationOfAConsistentRigRecoversTheTrueRigAndRaisesEvents" executed="True" result="Success" success="True" time="0.004" asserts="19" />
                  <test-case name="VrParity.Tests.ContextTests.CancelledCalibrationKeepsNoResultAndRaisesNothing" executed="True" result="Success" success="True" time="0.001" asserts="3" />
                  <test-case name="VrParity.Tests.ContextTests.DisposeStopsThePluginsWorkerThread" executed="True" result="Success" success="True" time="0.006" asserts="2" />
                  <test-case name="VrParity.Tests.ContextTests.DoubleDisposeIsSafeAndUseAfterDisposeThrows" executed="True" result="Success" success="True" time="0.001" asserts="8" />
                  <test-case name="VrParity.Tests.ContextTests.LibraryReportsTheAbiAndVersionOfThisPackage" executed="True" result="Success" success="True" time="0.000" asserts="4" />
                  <test-case name="VrParity.Tests.ContextTests.ManyContextsCanBeCreatedAndFinalisedWithoutLeakingHandles" executed="True" result="Success" success="True" time="0.005" asserts="1" />
                  <test-case name="VrParity.Tests.ContextTests.PluginCameraSourcesReportWhatTheyCannotOpen" executed="True" result="Success" success="True" time="0.001" asserts="6" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="HeaderTests" executed="True" result="Success" success="True" time="0.169" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.HeaderTests.EveryDefineMatchesVrpConstants" executed="True" result="Success" success="True" time="0.140" asserts="62" />
                  <test-case name="VrParity.Tests.HeaderTests.EveryEnumMatchesTheHeader" executed="True" result="Success" success="True" time="0.004" asserts="1" />
                  <test-case name="VrParity.Tests.HeaderTests.EveryFunctionMatchesTheHeader" executed="True" result="Success" success="True" time="0.005" asserts="1" />
                  <test-case name="VrParity.Tests.HeaderTests.EveryStructMatchesTheHeaderFieldByFieldAndByteByByte" executed="True" result="Success" success="True" time="0.007" asserts="1" />
                  <test-case name="VrParity.Tests.HeaderTests.HeaderParserFindsTheKnownItems" executed="True" result="Success" success="True" time="0.001" asserts="13" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="HeadOffsetTests" executed="True" result="Success" success="True" time="3.268" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.HeadOffsetTests.ARenderedSessionIsMeasuredAppliedSavedAndLoaded" executed="True" result="Success" success="True" time="3.264" asserts="14" />
                  <test-case name="VrParity.Tests.HeadOffsetTests.BeforeAnyMeasurementTheCallsSayWhy" executed="True" result="Success" success="True" time="0.001" asserts="5" />
                  <test-case name="VrParity.Tests.HeadOffsetTests.TheLatencySettingFollowsHowFramesAreStamped" executed="True" result="Success" success="True" time="0.000" asserts="4" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="MarshallingTests" executed="True" result="Success" success="True" time="0.069" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.MarshallingTests.AccelerometerReadingsGiveTheLevelCheckAndItsWarning" executed="True" result="Success" success="True" time="0.002" asserts="12" />
                  <test-case name="VrParity.Tests.MarshallingTests.BlankFramesAreCountedAndHintToShowTheMarkers" executed="True" result="Success" success="True" time="0.025" asserts="6" />
                  <test-case name="VrParity.Tests.MarshallingTests.ConfigWithDistinctValuesInEveryFieldRoundTrips" executed="True" result="Success" success="True" time="0.001" asserts="21" />
                  <test-case name="VrParity.Tests.MarshallingTests.DefaultConfigIsTheDocumentedOne" executed="True" result="Success" success="True" time="0.001" asserts="9" />
                  <test-case name="VrParity.Tests.MarshallingTests.DefaultSessionSettingsAreTheDocumentedOnes" executed="True" result="Success" success="True" time="0.000" asserts="13" />
                  <test-case name="VrParity.Tests.MarshallingTests.EveryCameraConfigFieldReachesThePluginInItsPlace" executed="True" result="Success" success="True" time="0.002" asserts="62" />
                  <test-case name="VrParity.Tests.MarshallingTests.InvalidSessionSettingsAreNamedAndKeepTheOldOnes" executed="True" result="Success" success="True" time="0.001" asserts="11" />
                  <test-case name="VrParity.Tests.MarshallingTests.ManagedLayoutRoundTripsThroughUnmanagedMemory" executed="True" result="Success" success="True" time="0.001" asserts="12" />
                  <test-case name="VrParity.Tests.MarshallingTests.OpenCvPoseIsConvertedLikeTheUnityOne" executed="True" result="Success" success="True" time="0.001" asserts="7" />
                  <test-case name="VrParity.Tests.MarshallingTests.ResultWarningsAreThePluginsFlags" executed="True" result="Success" success="True" time="0.002" asserts="11" />
                  <test-case name="VrParity.Tests.MarshallingTests.SessionSettingsWithDistinctValuesInEveryFieldRoundTrip" executed="True" result="Success" success="True" time="0.000" asserts="2" />
                  <test-case name="VrParity.Tests.MarshallingTests.StatusDetailsCountRejectionsAndCarryTheStandardErrors" executed="True" result="Success" success="True" time="0.001" asserts="15" />
                  <test-case name="VrParity.Tests.MarshallingTests.StatusInfoAndResultCarryPredictableValuesInEveryField" executed="True" result="Success" success="True" time="0.001" asserts="32" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="PackageTarballTests" executed="True" result="Inconclusive" success="False" time="0.020" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.PackageTarballTests.EachNativeLibraryIsImportedForItsPlatformOnly" executed="False" result="Ignored">
                    <reason>
                      <message><![CDATA[SetUp : fixture target/unity-package/com.vrparity.calibration-0.1.0.tgz not found (set VRPARITY_UNITY_TARBALL)]]></message>
                    </reason>
                  </test-case>
                  <test-case name="VrParity.Tests.PackageTarballTests.EveryAssetHasAMetaAndGuidsAreUnique" executed="False" result="Ignored">
                    <reason>
                      <message><![CDATA[SetUp : fixture target/unity-package/com.vrparity.calibration-0.1.0.tgz not found (set VRPARITY_UNITY_TARBALL)]]></message>
                    </reason>
                  </test-case>
                  <test-case name="VrParity.Tests.PackageTarballTests.TheManifestAndTheLegalFilesAreComplete" executed="False" result="Ignored">
                    <reason>
                      <message><![CDATA[SetUp : fixture target/unity-package/com.vrparity.calibration-0.1.0.tgz not found (set VRPARITY_UNITY_TARBALL)]]></message>
                    </reason>
                  </test-case>
                  <test-case name="VrParity.Tests.PackageTarballTests.ThePackagedPluginLoadsAndHasThisPackagesAbiVersion" executed="False" result="Ignored">
                    <reason>
                      <message><![CDATA[SetUp : fixture target/unity-package/com.vrparity.calibration-0.1.0.tgz not found (set VRPARITY_UNITY_TARBALL)]]></message>
                    </reason>
                  </test-case>
                  <test-case name="VrParity.Tests.PackageTarballTests.TheSourceTreesGuidsAreKept" executed="False" result="Ignored">
                    <reason>
                      <message><![CDATA[SetUp : fixture target/unity-package/com.vrparity.calibration-0.1.0.tgz not found (set VRPARITY_UNITY_TARBALL)]]></message>
                    </reason>
                  </test-case>
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="PackageTests" executed="True" result="Success" success="True" time="0.032" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.PackageTests.AssemblyDefinitionsSeparateThePlainApiFromUnity" executed="True" result="Success" success="True" time="0.001" asserts="8" />
                  <test-case name="VrParity.Tests.PackageTests.EveryAssetHasAMetaWithAUniqueGuidAndNoMetaIsOrphaned" executed="True" result="Success" success="True" time="0.021" asserts="1" />
                  <test-case name="VrParity.Tests.PackageTests.ManifestNamesThePackageVersionUnityAndSample" executed="True" result="Success" success="True" time="0.001" asserts="4" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="PersistenceTests" executed="True" result="Success" success="True" time="0.748" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.PersistenceTests.LoadingACorruptFileIsABadFileAndChangesNothing" executed="True" result="Success" success="True" time="0.031" asserts="28" />
                  <test-case name="VrParity.Tests.PersistenceTests.LoadWhileCollectingIsBusy" executed="True" result="Success" success="True" time="0.015" asserts="2" />
                  <test-case name="VrParity.Tests.PersistenceTests.RecordingOfAReplayedSessionCalibratesTheSameInTheRustReplay" executed="True" result="Success" success="True" time="0.643" asserts="17" />
                  <test-case name="VrParity.Tests.PersistenceTests.SaveThenLoadPublishesTheSameResultConfigAndSettings" executed="True" result="Success" success="True" time="0.031" asserts="15" />
                  <test-case name="VrParity.Tests.PersistenceTests.SaveWithoutAResultKeepsTheConfigurationOnly" executed="True" result="Success" success="True" time="0.015" asserts="4" />
                  <test-case name="VrParity.Tests.PersistenceTests.SavingIntoAMissingFolderIsAnIoErrorNamingTheFile" executed="True" result="Success" success="True" time="0.003" asserts="9" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="ReplayTests" executed="True" result="Success" success="True" time="1.588" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.ReplayTests.BottomUpColor32FramesGiveTheSameDetectionsAsTopDownGrey" executed="True" result="Success" success="True" time="0.076" asserts="23" />
                  <test-case name="VrParity.Tests.ReplayTests.FeedingAFrameAllocatesNothing" executed="True" result="Success" success="True" time="0.166" asserts="2" />
                  <test-case name="VrParity.Tests.ReplayTests.PluginRecordingReadsBackAsTheFedPosesAndGreyFrames" executed="True" result="Success" success="True" time="0.787" asserts="295" />
                  <test-case name="VrParity.Tests.ReplayTests.RecordedSessionCalibratesLikeTheRustReplay" executed="True" result="Success" success="True" time="0.544" asserts="30" />
                </results>
              </test-suite>
              <test-suite type="TestFixture" name="StatusTests" executed="True" result="Success" success="True" time="0.035" asserts="0">
                <results>
                  <test-case name="VrParity.Tests.StatusTests.BufferTooSmallIsHandledInsideTheMessageCopy" executed="True" result="Success" success="True" time="0.001" asserts="5" />
                  <test-case name="VrParity.Tests.StatusTests.BusyWhileCollecting" executed="True" result="Success" success="True" time="0.001" asserts="6" />
                  <test-case name="VrParity.Tests.StatusTests.CalibrationFailedForInconsistentInputNamesTheReason" executed="True" result="Success" success="True" time="0.001" asserts="5" />
                  <test-case name="VrParity.Tests.StatusTests.EveryNonOkStatusMapsToItsOwnExceptionType" executed="True" result="Success" success="True" time="0.002" asserts="121" />
                  <test-case name="VrParity.Tests.StatusTests.InvalidArgumentCarriesThePluginMessage" executed="True" result="Success" success="True" time="0.000" asserts="8" />
                  <test-case name="VrParity.Tests.StatusTests.InvalidConfigKeepsTheOldConfiguration" executed="True" result="Success" success="True" time="0.000" asserts="8" />
                  <test-case name="VrParity.Tests.StatusTests.NoResultBeforeTheFirstCalibration" executed="True" result="Success" success="True" time="0.000" asserts="3" />
                  <test-case name="VrParity.Tests.StatusTests.NotFiniteNamesTheArgument" executed="True" result="Success" success="True" time="0.001" asserts="9" />
                  <test-case name="VrParity.Tests.StatusTests.NotUnitQuaternionNamesTheField" executed="True" result="Success" success="True" time="0.001" asserts="3" />
                  <test-case name="VrParity.Tests.StatusTests.NullPointerFromTheRawApiIsReported" executed="True" result="Success" success="True" time="0.001" asserts="3" />
                </results>
              </test-suite>
            </results>
          </test-suite>
        </results>
      </test-suite>
    </results>
  </test-suite>
</test-results>