<!DOCTYPE PickedPoints [<!ENTITY e SYSTEM "file:///etc/passwd">]>
<PickedPoints>
<point x="0" y="0" z="0" active="1" name="&e;"/>
</PickedPoints>
