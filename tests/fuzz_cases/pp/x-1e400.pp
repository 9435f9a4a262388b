<!DOCTYPE PickedPoints>
<PickedPoints>
<point x="1e400" y="0" z="0" active="1" name="nose_tip"/>
</PickedPoints>
