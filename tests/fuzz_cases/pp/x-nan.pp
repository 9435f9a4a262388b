<!DOCTYPE PickedPoints>
<PickedPoints>
<point x="nan" y="0" z="0" active="1" name="nose_tip"/>
</PickedPoints>
