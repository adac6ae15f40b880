<?xml version="1.0" encoding="utf-8"?>
<!-- foldgen material "cloth": matte woven fabric. Principled BSDF with a broad sheen (the soft
     brightening at grazing angles that makes fabric folds read) and a weak, rough specular.
     Two-sided. `color` is the linear base colour. -->
<bsdf version="3.0.0" type="twosided" id="material">
    <default name="color" value="0.20, 0.28, 0.42"/>
    <default name="roughness" value="0.9"/>
    <default name="sheen" value="0.8"/>
    <default name="specular" value="0.25"/>
    <bsdf type="principled">
        <rgb name="base_color" value="$color"/>
        <float name="roughness" value="$roughness"/>
        <float name="sheen" value="$sheen"/>
        <float name="sheen_tint" value="0.3"/>
        <float name="specular" value="$specular"/>
        <float name="metallic" value="0"/>
    </bsdf>
</bsdf>
