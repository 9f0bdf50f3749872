"""Materials: what is physical is accepted, what is not is refused naming the material and its
values; the library's own materials are all physical."""
import pytest

from calib.errors import ModelError
from scenes import materials
from scenes.materials import Material


@pytest.mark.parametrize("kwargs", [dict(nir_albedo=1.2), dict(rgb_albedo=(0.5, -0.1, 0.5)),
                                    dict(specular=1.5), dict(nir_transmission=-0.1), dict(rgb_albedo=(0.5, 0.5))])
def test_values_outside_0_to_1_or_not_three_colours_are_refused_naming_the_material(kwargs):
    args = dict(name="chrome", nir_albedo=0.5, rgb_albedo=(0.5, 0.5, 0.5)) | kwargs
    with pytest.raises(ModelError, match=r"^material 'chrome': albedos, specular and transmission must be in "
                                         r"\[0, 1\] with 3 RGB values, found nir="):
        Material(**args)


def test_the_edges_of_the_range_and_the_librarys_materials_are_accepted():
    m = Material("black hole", 0.0, (1.0, 1.0, 1.0), specular=1.0, nir_transmission=1.0)
    assert (m.nir_albedo, m.specular, m.nir_transmission) == (0.0, 1.0, 1.0)
    named = [v for v in vars(materials).values() if isinstance(v, Material)]
    assert len(named) >= 10 and len({m.name for m in named}) == len(named)
    assert materials.TONER.nir_albedo < materials.PAPER.nir_albedo    # a print shows in the IR image
