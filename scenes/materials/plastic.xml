<?xml version="1.0" encoding="utf-8"?>
<!-- foldgen material "plastic": a glossy plastic sheet. Rough dielectric coating over a
     diffuse base; highlights run along fold crests. Two-sided. `alpha` is the GGX roughness. -->
<bsdf version="3.0.0" type="twosided" id="material">
    <default name="color" value="0.60, 0.16, 0.10"/>
    <default name="alpha" value="0.12"/>
    <bsdf type="roughplastic">
        <string name="distribution" value="ggx"/>
        <float name="alpha" value="$alpha"/>
        <rgb name="diffuse_reflectance" value="$color"/>
        <float name="int_ior" value="1.49"/>
    </bsdf>
</bsdf>
