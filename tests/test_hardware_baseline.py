"""The paper preset's hardware-loop figures, held to what they were before the hardware
loop became a mode of the one closed loop (recorded with the loop of its own plant,
RK4 and C driver, on the paper's functions, then the paper preset's gimbal model).

The numbers below were printed by that code: ``isp compare --hardware --json --duration 2
--motion sine``, ``isp sample-rate --controller pid --controller smc --duration 0.2
--motion sine --json``, and ``simulate_hardware`` on the default boat for 0.5 s with the
[hardware] settings of :data:`SENSORS`. The loop is now the gimbal model's plant and
the closed loop's step on the motion's knots; the figures stay to :data:`FIGURE_RTOL`.
The boat's figures (:data:`BOAT_HALF_SECOND`) were recorded again when the boat's roll
and pitch moved into quadrature with the wave elevation (they follow its slope): the
same code with the boat as it was still gave the old ones to that tolerance.
"""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.board.hardware import simulate_hardware
from isp_codegen.config import SMALL_GIMBAL, HardwareSettings
from isp_codegen.errors import SimulationDiverged
from isp_codegen.loop import compiled
from isp_codegen.motion import BoatMotion
from isp_codegen.results.metrics import compute_metrics

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")

#: Every figure, relative: the acceptance bound. Measured: 6e-10 (compare's sine, the
#: pid row's), 4e-11 (sample-rate), 2e-11 (the boat's sensor sets).
FIGURE_RTOL = 1e-9
#: Health's per-joint diagnostics over its window after the start-up: the share of
#: the torque's power above 20 Hz is a small part (1e-3) of the whole, so the rounding
#: of the plant's terms (the gimbal model's against the paper's functions, 1e-14)
#: reaches it amplified. Measured 3.6e-9 (afsmc's yaw).
HEALTH_RTOL = 1e-7
#: smc from the reference with ideal sensors: its first sample's error is the last bit of
#: two computations of the reference rate (the C's, CasADi's), which sign(s) turns into
#: a kick of the switching gain, and both are now other code (the paper preset's C is
#: printed from the gimbal's chain; the plant's rates are the preset's). Measured 7.9e-5
#: of the MAE over 0.5 s.
SMC_FROM_THE_REFERENCE_RTOL = 1e-3
#: The float build: the paper preset's embedded C is printed from the gimbal's own chain,
#: its float arithmetic in another order than the paper's derivation's files were.
#: Measured 1.5e-5 (float smc's yaw MAE).
FLOAT_RTOL = 1e-4

#: The [hardware] sets of the boat's runs.
SENSORS = {
    "ideal": HardwareSettings(),
    "small": SMALL_GIMBAL,
    "encrate": replace(SMALL_GIMBAL, joint_rate="encoder",
                       gyro_bias=np.array([1e-4, -2e-4, 3e-5]), sample_rate=5000.0),
    "nodelay_lag": HardwareSettings(sample_rate=2000.0, motor_bandwidth=300.0,
                                    encoder_counts=4096),
    "float": replace(SMALL_GIMBAL, precision="float"),
}
#: The figures compare --hardware's rows are held to (every one of its JSON's).
FIGURES = ("mae", "rmse", "max_abs", "torque_rms", "torque_peak", "chattering",
           "torque_hf_share", "pointing_error_mean", "pointing_error_max")

#: Recorded before the change (see the module docstring).
COMPARE_SINE_2S = {'afsmc@hardware': {'mae': {'roll': 0.00015607302146704283,
                                              'pitch': 5.479851352062407e-05,
                                              'yaw': 0.0006451530753236223},
                                      'rmse': {'roll': 0.00016109651802188906,
                                               'pitch': 5.542081074931257e-05,
                                               'yaw': 0.0006537858655050113},
                                      'max_abs': {'roll': 0.00018117151836768985,
                                                  'pitch': 5.8269345357502694e-05,
                                                  'yaw': 0.000680362925123152},
                                      'torque_rms': {'roll': 0.010581866170774508,
                                                     'pitch': 0.010219884589363813,
                                                     'yaw': 0.010201634267884507},
                                      'torque_peak': {'roll': 0.01663245420619131,
                                                      'pitch': 0.010588480969515266,
                                                      'yaw': 0.010637013949910706},
                                      'chattering': {'roll': 0.7429159147437095,
                                                     'pitch': 0.1604529212852156,
                                                     'yaw': 0.005943007260801557},
                                      'torque_hf_share': {'roll': 0.006010701307119946,
                                                          'pitch': 0.0005482165636578819,
                                                          'yaw': 0.002702893409019015},
                                      'pointing_error_mean': 0.0006470031006781451,
                                      'pointing_error_max': 0.0006816956672960689},
                   'pid@hardware': {'mae': {'roll': 0.0008936810013036125,
                                            'pitch': 0.0008313512763663988,
                                            'yaw': 0.0002918586776552988},
                                    'rmse': {'roll': 0.0010946467261836283,
                                             'pitch': 0.0008949979860664353,
                                             'yaw': 0.00040498739203747664},
                                    'max_abs': {'roll': 0.002005559775400928,
                                                'pitch': 0.0014403296489135659,
                                                'yaw': 0.0007892548129122693},
                                    'torque_rms': {'roll': 0.010496092717863417,
                                                   'pitch': 0.010023167674075134,
                                                   'yaw': 0.010202661303958775},
                                    'torque_peak': {'roll': 0.0110538571454176,
                                                    'pitch': 0.010490608412134991,
                                                    'yaw': 0.010346722887084046},
                                    'chattering': {'roll': 0.46993476630638387,
                                                   'pitch': 0.19304249349214256,
                                                   'yaw': 0.0063084627182330945},
                                    'torque_hf_share': {'roll': 0.0011615138117488182,
                                                        'pitch': 0.00016054238452777004,
                                                        'yaw': 0.004826444947166207},
                                    'pointing_error_mean': 0.0009076966412955322,
                                    'pointing_error_max': 0.0014408648276565822},
                   'smc@hardware': {'mae': {'roll': 0.0006386957471688798,
                                            'pitch': 7.358273957887263e-05,
                                            'yaw': 9.76118914988918e-05},
                                    'rmse': {'roll': 0.0006609091315392215,
                                             'pitch': 7.462048864976986e-05,
                                             'yaw': 9.916111661693411e-05},
                                    'max_abs': {'roll': 0.0007556576617526733,
                                                'pitch': 7.949907707719556e-05,
                                                'yaw': 0.00011459130977219817},
                                    'torque_rms': {'roll': 1.1428683949809029,
                                                   'pitch': 3.2118867784534557,
                                                   'yaw': 1.005473935231709},
                                    'torque_peak': {'roll': 1.2449649534795704,
                                                    'pitch': 3.393865588858033,
                                                    'yaw': 1.0116178365596646},
                                    'chattering': {'roll': 22855.7580965384,
                                                   'pitch': 64234.35240079056,
                                                   'yaw': 19925.35623967407},
                                    'torque_hf_share': {'roll': 0.9999621935701098,
                                                        'pitch': 0.999995542052999,
                                                        'yaw': 0.9999999701928943},
                                    'pointing_error_mean': 0.000122728049955841,
                                    'pointing_error_max': 0.00013882514740227206}}
COMPARE_SINE_2S_HEALTH = {'afsmc@hardware': {'roll': {'torque_hf_share': 0.007790250616912045,
                                                      'switching_rate_hz': 46.40627657077297,
                                                      'q_min_rad': -0.08599555231145752,
                                                      'q_max_rad': 0.0},
                                             'pitch': {'torque_hf_share': 0.0006605448762421155,
                                                       'switching_rate_hz': 12.518541597477968,
                                                       'q_min_rad': -0.05442205420384556,
                                                       'q_max_rad': -0.0},
                                             'yaw': {'torque_hf_share': 0.0013192627348051836,
                                                     'switching_rate_hz': 20.889502890129783,
                                                     'q_min_rad': -0.029952984526062838,
                                                     'q_max_rad': 0.0}},
                          'pid@hardware': {'roll': {'torque_hf_share': 0.0014734203287947185,
                                                    'switching_rate_hz': 30.014773806518498,
                                                    'q_min_rad': -0.08633816568837444,
                                                    'q_max_rad': 0.0},
                                           'pitch': {'torque_hf_share': 0.000137508993385812,
                                                     'switching_rate_hz': 17.639809869924285,
                                                     'q_min_rad': -0.05403009810401526,
                                                     'q_max_rad': -0.0},
                                           'yaw': {'torque_hf_share': 0.008533563472107729,
                                                   'switching_rate_hz': 63.13118171035983,
                                                   'q_min_rad': -0.030670157725177827,
                                                   'q_max_rad': 0.0}},
                          'smc@hardware': {'roll': {'torque_hf_share': 0.9999623156488118,
                                                    'switching_rate_hz': 9999.815476022963,
                                                    'q_min_rad': -0.08551687437301375,
                                                    'q_max_rad': 0.0},
                                           'pitch': {'torque_hf_share': 0.9999970607132072,
                                                     'switching_rate_hz': 9999.986746060045,
                                                     'q_min_rad': -0.05440587744213567,
                                                     'q_max_rad': -0.0},
                                           'yaw': {'torque_hf_share': 0.9999999646450688,
                                                   'switching_rate_hz': 9908.955967602413,
                                                   'q_min_rad': -0.03053367723711825,
                                                   'q_max_rad': 0.0}}}
BOAT_HALF_SECOND = {'boat/ideal/afsmc': {'mae': {'roll': 0.00017299513610882504,
                              'pitch': 5.05711417854906e-05,
                              'yaw': 0.000539626907461802},
                      'pointing_error_max': 0.000650985906641125},
 'boat/ideal/pid': {'mae': {'roll': 0.0008636427640764852,
                            'pitch': 0.000475427142461658,
                            'yaw': 0.0006004262713168019},
                    'pointing_error_max': 0.001195988278423865},
 'boat/ideal/smc': {'mae': {'roll': 0.0010264125235228906,
                            'pitch': 8.661530371702608e-05,
                            'yaw': 8.91806132562276e-05},
                    'pointing_error_max': 0.00017657615845964212},
 'boat/small/afsmc': {'diverged_at_s': 0.1388},
 'boat/small/pid': {'mae': {'roll': 0.000790314522699572,
                            'pitch': 0.00044845887812767517,
                            'yaw': 0.00047115139561981995},
                    'pointing_error_max': 0.0010444149910167043},
 'boat/small/smc': {'mae': {'roll': 0.00046093580152501784,
                            'pitch': 9.360816308328474e-05,
                            'yaw': 0.00011204541733934058},
                    'pointing_error_max': 0.00023767103781726184},
 'boat/encrate/afsmc': {'diverged_at_s': 0.0115},
 'boat/encrate/pid': {'diverged_at_s': 0.027},
 'boat/encrate/smc': {'mae': {'roll': 0.008485458828801366,
                              'pitch': 0.0024676642605950404,
                              'yaw': 0.005172727437637557},
                      'pointing_error_max': 0.00782805629957439},
 'boat/nodelay_lag/afsmc': {'diverged_at_s': 0.09240000000000001},
 'boat/nodelay_lag/pid': {'mae': {'roll': 0.002178010604007492,
                                  'pitch': 0.0004140126204395045,
                                  'yaw': 0.0006756796346293521},
                          'pointing_error_max': 0.001156683582455091},
 'boat/nodelay_lag/smc': {'mae': {'roll': 0.0006264686865053753,
                                  'pitch': 0.0005157648213989834,
                                  'yaw': 0.0008266573437163878},
                          'pointing_error_max': 0.0013928721794143803},
 'boat/float/afsmc': {'diverged_at_s': 0.1388},
 'boat/float/pid': {'mae': {'roll': 0.0007903157193642563,
                            'pitch': 0.0004484587420670226,
                            'yaw': 0.0004711515268855287},
                    'pointing_error_max': 0.0010444141980540634},
 'boat/float/smc': {'mae': {'roll': 0.0004609387797974702,
                            'pitch': 9.361467227300441e-05,
                            'yaw': 0.00011204535227981617},
                    'pointing_error_max': 0.00023767592519911086}}
SAMPLE_RATE_SINE = {('pid', 'ideal'): {'slowest_hz': 2500.0,
                                       'threshold': 0.002017517126865489,
                                       'probes': [(99999.99999999999,
                                                   True,
                                                   0.0010087585634327445),
                                                  (49999.99999999999, True, 0.001008777446089177),
                                                  (24999.999999999996,
                                                   True,
                                                   0.0010088152100952523),
                                                  (12499.999999999998,
                                                   True,
                                                   0.0010088907328811773),
                                                  (6249.999999999999,
                                                   True,
                                                   0.0010090417575517219),
                                                  (3124.9999999999995,
                                                   True,
                                                   0.0010093437233135495),
                                                  (2500.0, True, 0.0010094945168072262),
                                                  (2439.024390243902, False, None),
                                                  (2380.9523809523807, False, None),
                                                  (2272.7272727272725, False, None),
                                                  (2083.333333333333, False, None),
                                                  (1562.4999999999998, False, None)]},
                    ('pid', 'small-gimbal'): {'slowest_hz': 5882.35294117647,
                                              'threshold': 0.002052170725084864,
                                              'probes': [(99999.99999999999,
                                                          True,
                                                          0.001026085362542432),
                                                         (49999.99999999999,
                                                          True,
                                                          0.001002443148292537),
                                                         (24999.999999999996,
                                                          True,
                                                          0.0009903006048496382),
                                                         (12499.999999999998,
                                                          True,
                                                          0.0010018444611666),
                                                         (6249.999999999999,
                                                          True,
                                                          0.0010116931939313915),
                                                         (5882.35294117647,
                                                          True,
                                                          0.0010086087230800215),
                                                         (5555.555555555556, False, None),
                                                         (5000.0, False, None),
                                                         (4166.666666666666, False, None),
                                                         (3124.9999999999995, False, None)]},
                    ('smc', 'ideal'): {'slowest_hz': 7142.857142857142,
                                       'threshold': 0.0002326754032746635,
                                       'probes': [(99999.99999999999,
                                                   True,
                                                   0.00011633770163733175),
                                                  (49999.99999999999,
                                                   True,
                                                   0.00011642274804614748),
                                                  (24999.999999999996,
                                                   True,
                                                   0.00011751668939801936),
                                                  (12499.999999999998,
                                                   True,
                                                   0.00012678626615523488),
                                                  (8333.333333333332,
                                                   True,
                                                   0.00015571198119433105),
                                                  (7142.857142857142,
                                                   True,
                                                   0.00021275867795648984),
                                                  (6666.666666666666,
                                                   False,
                                                   0.0002503276715417358),
                                                  (6249.999999999999,
                                                   False,
                                                   0.00029449593548652687)]},
                    ('smc', 'small-gimbal'): {'slowest_hz': 11111.111111111111,
                                              'threshold': 9.372937709360791e-05,
                                              'probes': [(99999.99999999999,
                                                          True,
                                                          4.6864688546803955e-05),
                                                         (49999.99999999999,
                                                          True,
                                                          5.0239841415683925e-05),
                                                         (24999.999999999996,
                                                          True,
                                                          6.440447776700746e-05),
                                                         (12499.999999999998,
                                                          True,
                                                          7.295510872485668e-05),
                                                         (11111.111111111111,
                                                          True,
                                                          7.857192340203106e-05),
                                                         (10000.0, False, 0.0001002470569529394),
                                                         (8333.333333333332,
                                                          False,
                                                          0.00011483016743849763),
                                                         (6249.999999999999,
                                                          False,
                                                          0.000201934058209957)]}}
SAMPLE_RATE_CONTINUOUS = {'pid': {'mae': {'roll': 0.0004413944901599173,
                                          'pitch': 0.0004246751422939812,
                                          'yaw': 0.00037479282221399013},
                                  'pointing_max': 0.0010119402379360906},
                          'smc': {'mae': {'roll': 0.0006226915047378313,
                                          'pitch': 9.616158586228138e-05,
                                          'yaw': 1.0237851192357714e-06},
                                  'pointing_max': 0.00011634604018863888}}

def _close(actual, expected, rtol: float, where: str) -> None:
    if isinstance(expected, dict):
        assert set(actual) == set(expected), where
        for key in expected:
            _close(actual[key], expected[key], rtol, f"{where}/{key}")
    elif expected is None:
        assert actual is None, where
    else:
        assert actual == pytest.approx(expected, rel=rtol, abs=0), where


def test_compare_hardware_on_the_sine_keeps_its_figures(capsys):
    status = cli.main(["compare", "--hardware", "--json", "--duration", "2", "--motion", "sine"])
    rows = json.loads(capsys.readouterr().out)["controllers"]
    assert status == 0
    for row, figures in COMPARE_SINE_2S.items():
        for name, value in figures.items():
            _close(rows[row][name], value, FIGURE_RTOL, f"{row}/{name}")
        for joint, health in COMPARE_SINE_2S_HEALTH[row].items():
            for name, value in health.items():
                _close(rows[row]["health"]["joints"][joint][name], value, HEALTH_RTOL,
                       f"{row}/health/{joint}/{name}")


def test_sample_rate_keeps_its_search(capsys):
    status = cli.main(["sample-rate", "--controller", "pid", "--controller", "smc",
                       "--duration", "0.2", "--motion", "sine", "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert status == 0
    assert payload["joints"] == ["roll", "pitch", "yaw"]
    _close(payload["continuous"], SAMPLE_RATE_CONTINUOUS, FIGURE_RTOL, "continuous")
    results = {(r["controller"], r["sensors"]): r for r in payload["results"]}
    assert set(results) == set(SAMPLE_RATE_SINE)
    for key, expected in SAMPLE_RATE_SINE.items():
        found = results[key]
        assert found["slowest_hz"] == pytest.approx(expected["slowest_hz"], rel=1e-12), key
        _close(found["threshold"], expected["threshold"], FIGURE_RTOL, f"{key}/threshold")
        probes = [(p["rate_hz"], p["holds"], p["pointing_max"]) for p in found["probes"]]
        assert [p[:2] for p in probes] == [p[:2] for p in expected["probes"]], key
        for (rate, _, pointing), (_, _, recorded) in zip(probes, expected["probes"]):
            _close(pointing, recorded, FIGURE_RTOL, f"{key}/{rate:g} Hz")


@pytest.mark.parametrize("case", list(BOAT_HALF_SECOND))
def test_the_boat_with_each_set_of_sensors_keeps_its_figures(case):
    _, sensors, controller = case.split("/")
    expected = BOAT_HALF_SECOND[case]
    if "diverged_at_s" in expected:
        with pytest.raises(SimulationDiverged) as diverged:
            simulate_hardware(controller, BoatMotion(), 0.5, hardware=SENSORS[sensors])
        assert diverged.value.t == pytest.approx(expected["diverged_at_s"], rel=1e-12)
        return
    run = simulate_hardware(controller, BoatMotion(), 0.5, hardware=SENSORS[sensors])
    figures = compute_metrics(run)
    rtol = {"float": FLOAT_RTOL}.get(sensors, FIGURE_RTOL)
    if (sensors, controller) == ("ideal", "smc"):
        rtol = SMC_FROM_THE_REFERENCE_RTOL
    _close(figures["mae"], expected["mae"], rtol, f"{case}/mae")
    _close(figures["pointing_error_max"], expected["pointing_error_max"], rtol, f"{case}/pointing")
