<?xml version="1.0" encoding="utf-8"?>
<!-- foldgen material "clay": neutral matte grey, two-sided (sheets are seen from both sides). -->
<bsdf version="3.0.0" type="twosided" id="material">
    <default name="color" value="0.45, 0.45, 0.43"/>
    <bsdf type="diffuse">
        <rgb name="reflectance" value="$color"/>
    </bsdf>
</bsdf>
