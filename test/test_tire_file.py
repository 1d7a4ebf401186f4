"""Tire YAML files: the shipped ones load with the report's constants; bad ones name the field."""

import pytest
import yaml

from tire_shell_ros.model.units import INCH_m, PSI_Pa
from tire_shell_ros.tire_file import load_tire, resolve_tire_path, save_tire, TireFileError


def test_shipped_tires_carry_the_report_constants():
    bias, belted = load_tire('bias_ply_7.50x14'), load_tire('belted_7.50x14')
    assert (bias.KA, belted.KA) == (350.0, 190.0)
    assert bias.outer_radius_m == pytest.approx(13.35 * INCH_m, rel=1e-5)
    assert bias.youngs_modulus_Pa == pytest.approx(2500 * PSI_Pa, rel=1e-6)
    assert bias.density_kg_m3 == pytest.approx(1068.7, rel=1e-4)
    assert bias.inflation_pressure_Pa == pytest.approx(24 * PSI_Pa, rel=1e-6)
    assert bias.viscous_c_bar == 0.13


def write(tmp_path, mutate):
    document = yaml.safe_load(resolve_tire_path('bias_ply_7.50x14').read_text())
    mutate(document)
    path = tmp_path / 'tire.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.mark.parametrize('mutate,words', [
    (lambda d: d['shell'].pop('thickness_m'), 'missing field shell.thickness_m'),
    (lambda d: d['foundation'].update(KA=-3.0), 'foundation.KA'),
    (lambda d: d['shell'].update(youngs_modulus_Pa='2500 psi'), 'shell.youngs_modulus_Pa'),
    (lambda d: d['shell'].update(width_in=4.6), 'width_in'),
    (lambda d: d.update(inflation_pressure_psi=24), 'inflation_pressure_psi'),
    (lambda d: d['shell'].update(outer_radius_m=0.2), 'outer_radius_m'),
])
def test_bad_tire_file_names_the_field(tmp_path, mutate, words):
    path = write(tmp_path, mutate)
    with pytest.raises(TireFileError) as info:
        load_tire(str(path))
    assert words in str(info.value) and str(path) in str(info.value)


def test_unknown_name_lists_the_shipped_tires():
    with pytest.raises(TireFileError, match='belted_7.50x14'):
        load_tire('no_such_tire')


def test_save_round_trip_and_no_overwrite(tmp_path):
    tire = load_tire('belted_7.50x14').replace(name='mine', KA=222.0)
    path = save_tire(tire, tmp_path / 'mine.yaml')
    assert load_tire(str(path)) == tire
    with pytest.raises(TireFileError, match='exists'):
        save_tire(tire, path)


def test_flat_record_round_trip_and_ranges():
    """A table header's tire record is checked as a tire file is (tire_from_record)."""
    from tire_shell_ros.tire_file import tire_from_record
    for name in ('bias_ply_7.50x14', 'belted_7.50x14'):
        tire = load_tire(name)
        assert tire_from_record(tire.as_dict()) == tire
    record = load_tire('bias_ply_7.50x14').as_dict()
    with pytest.raises(TireFileError, match='shell.outer_radius_m'):
        tire_from_record(dict(record, outer_radius_m=0.0), source='header')
    with pytest.raises(TireFileError, match='entries'):
        tire_from_record({k: v for k, v in record.items() if k != 'KA'})
